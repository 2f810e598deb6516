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


#: erti's frame in words, written into every result and mesh file.
FRAME_DESCRIPTION = (
    "origin at the edge base; occluding wall along +x at y=0; hidden scene y>0; z up; "
    "metres, radians"
)

# --- plausibility bounds on measurements (docs/limits.md) -------------------------------
#: Histogram bin widths accepted (s): 0.1 ps to 10 ns. TCSPC electronics bin at 1-100 ps;
#: a bin of 10 ns is already 1.5 m of range, coarser than any room's detail.
MIN_BIN_WIDTH_S = 1e-13
MAX_BIN_WIDTH_S = 1e-8

#: Histogram windows (num_bins x bin_width) a 2020-style .mat file may declare (s): from
#: 1 ns (15 cm of range) to 10 us (1.5 km). Used to tell spots from bins.
MIN_WINDOW_S = 1e-9
MAX_WINDOW_S = 1e-5

#: Largest total photon count of a measurement: 2**53, below which every sum of counts
#: (rebinning, differencing, totals) is exact in float64 and cannot overflow int64.
MAX_TOTAL_COUNTS = 2**53

#: Smallest angular span (rad) of the spot arc: 5 deg. Narrower arcs make wedges so
#: thin that their differences hold no signal; the 2020 arc spans 171 deg.
MIN_SPOT_SPAN_RAD = math.radians(5.0)

#: Dwell times per spot accepted (s): 1 us (one laser pulse train) to 10^7 s (about four
#: months).
MIN_DWELL_S = 1e-6
MAX_DWELL_S = 1e7
