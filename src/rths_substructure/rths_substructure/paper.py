"""Figures printed in the paper, for side-by-side comparison (never used as results)."""

from __future__ import annotations

TABLE4_UNCOMPENSATED: dict[float, dict[str, float]] = {
    10.0: {'delay_ms': 16.7, 'fitted_delay_ms': 17.8, 'rmse_percent': 75.6},
    20.0: {'delay_ms': 20.8, 'fitted_delay_ms': 23.4, 'rmse_percent': 135.2},
    30.0: {'delay_ms': 21.1, 'fitted_delay_ms': 22.3, 'rmse_percent': 137.3},
}
"""Table 4: measured delay and RMS error without compensation, BLWN 0.2 in, per bandwidth (Hz)."""


def table4_row(bandwidth_hz: float) -> dict[str, float] | None:
    """The Table 4 row for a BLWN bandwidth, if the paper has one."""
    return TABLE4_UNCOMPENSATED.get(float(bandwidth_hz))
