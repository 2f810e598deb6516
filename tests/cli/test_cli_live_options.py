"""``erti live``: options the chosen mode would ignore, or out of range, are refused up
front in one line (the sessions themselves are stubbed: no sampling here)."""

from __future__ import annotations

import types

import numpy as np
import pytest

from erti.cli import main


@pytest.fixture
def sessions(monkeypatch):
    """Stub replay and watch; record what they were given."""
    import erti.live.session as session

    seen = {}

    def replay(meas, output, **kw):
        seen["replay"] = kw
        return types.SimpleNamespace()

    def watch(folder, output, **kw):
        seen["watch"] = kw
        return None  # no spot taken: exit 1

    monkeypatch.setattr(session, "replay", replay)
    monkeypatch.setattr(session, "watch", watch)
    return seen


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--replay", "{m}", "--max-dwell-s", "5"], "--max-dwell-s applies only with --adaptive"),
        (["--replay", "{m}", "--dwell-step-s", "1"], "--dwell-step-s applies only with --adaptive"),
        (["--replay", "{m}", "--on-bad-spot", "stop"], "--on-bad-spot applies only to --watch"),
        (["--watch", "{d}", "--spots", "3", "--spot-span-rad", "0"], "--spot-span-rad must lie"),
        (["--watch", "{d}", "--spots", "3", "--spot-span-rad", "-1"], "--spot-span-rad must lie"),
        (["--watch", "{d}", "--spots", "3", "--spot-span-rad", "nan"], "--spot-span-rad must lie"),
        (
            ["--watch", "{d}", "--spot-span-rad", "1.5"],
            "--spot-span-rad with --watch needs --spots",
        ),
    ],
)
def test_ignored_or_impossible_options_are_refused(
    meas_file, tmp_path, capsys, sessions, extra, words
):
    """Each was ignored without a word (exit 0, or a watch that waits with the default
    span in place of the one given: 0 was taken as 'not given', and without --spots the
    span was never used)."""
    out = tmp_path / "o.json"
    argv = [a.format(m=meas_file, d=tmp_path) for a in extra]
    assert main(["live", *argv, "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and err.count("\n") == 1, err
    assert words in err, err
    assert not sessions and not out.exists()


def test_adaptive_default_step_fits_a_short_dwell(meas_file, tmp_path, sessions):
    """The default dwell step (5 s) made --adaptive fail on a file of 1 s spots ('dwell
    step must lie in [0.001, 1] s, got 5.0', a value the user never gave); it is now at
    most the maximum dwell."""
    out = tmp_path / "o.json"
    argv = ["live", "--replay", str(meas_file), "-o", str(out), "--adaptive", "--quiet"]
    assert main(argv) == 0
    policy = sessions["replay"]["adaptive"]
    assert (policy.max_dwell_s, policy.step_s) == (1.0, 1.0)
    assert main([*argv, "--dwell-step-s", "0.25"]) == 0
    assert sessions["replay"]["adaptive"].step_s == 0.25


def test_watch_span_with_spots_sets_the_step(tmp_path, sessions):
    assert main(["live", "--watch", str(tmp_path), "-o", str(tmp_path / "o.json"),
                 "--spots", "5", "--spot-span-rad", "2.0", "--quiet"]) == 1  # fmt: skip
    spot = types.SimpleNamespace(
        counts=np.zeros(100), bin_width_s=16e-12, first_bin_s=0.0, irf=None
    )
    settings = sessions["watch"]["settings_for"](spot)
    assert settings.spot_step_rad == pytest.approx(0.5)
    assert sessions["watch"]["on_bad_spot"] == "skip"
