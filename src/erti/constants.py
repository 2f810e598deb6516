"""Physical constants and the 2020 hardware defaults (SI units)."""

import math

#: Speed of light in vacuum (m/s).
SPEED_OF_LIGHT_M_PER_S = 299_792_458.0

#: Native histogram bin width of the 2020 hardware (s).
NATIVE_BIN_WIDTH_S = 16e-12

#: Number of histogram bins of the 2020 hardware (50 ns window).
NATIVE_NUM_BINS = 3124

#: Angular span of the 2020 spot arc when angles are not stored (rad): the authors'
#: figures place the wedges evenly from azimuth pi down to pi/20.
DEFAULT_SPOT_SPAN_RAD = 0.95 * math.pi


def time_to_range_m(time_s):
    """Round-trip time of flight (s) to one-way range from the edge base (m): r = c t / 2."""
    return 0.5 * SPEED_OF_LIGHT_M_PER_S * time_s


def range_to_time_s(range_m):
    """One-way range from the edge base (m) to round-trip time of flight (s): t = 2 r / c."""
    return 2.0 * range_m / SPEED_OF_LIGHT_M_PER_S
