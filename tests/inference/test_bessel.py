"""log I_v(x) for the exact Skellam likelihood, against arbitrary-precision mpmath."""

import mpmath
import numpy as np
import pytest

from erti.inference.posterior import log_bessel_i

CASES = [
    (0.0, 1.0),
    (3.0, 0.5),
    (20.0, 40.0),
    (60.0, 30.0),
    (200.0, 50.0),
    (1000.0, 100.0),  # scipy's ive underflows here: asymptotic branch
    (500.0, 20.0),
    (2000.0, 30.0),
    (3000.0, 600.0),
    (9685.0, 62487.0),  # a real 2020-like bin: |y| ~ 1e4, counts ~ 3e4
]


@pytest.mark.parametrize(("order", "x"), CASES)
def test_log_bessel_i_matches_mpmath(order, x):
    expected = float(mpmath.log(mpmath.besseli(order, x, maxterms=10**6)))
    got = float(log_bessel_i(np.array([order]), np.array([x]))[0])
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)
