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


RTHS_PAPER: dict[tuple[str, str], dict[str, float]] = {
    ('elcentro', 'none'): {'delay_ms': 16.03, 'rmse_percent': 4.70, 'rmse_rths_percent': 16.39},
    ('elcentro', 'fir'): {'delay_ms': 1.0, 'rmse_percent': 0.5, 'rmse_rths_percent': 2.35},
    ('blwn', 'none'): {'delay_ms': 16.33},
    ('blwn', 'fir'): {'delay_ms': 1.0},
}
"""Section 6.2 (Figs. 10-12): RTHS of the frame without compensation and with the LS/WLS FIR
compensators (f_c = 32 Hz). The FIR figures are the text's "under 1 ms", "around 0.5 %" and
"around 2.35 %"; the paper gives no BLWN RMS figures in its text."""


FIR_WORDING: dict[str, str] = {
    'delay_ms': 'under',
    'rmse_percent': 'about',
    'rmse_rths_percent': 'about',
}
"""How the paper's text states its FIR figures (Section 6.2)."""


def rths_paper_row(ground: str, compensator: str) -> dict[str, float] | None:
    """The paper's RTHS figures for a ground motion (``elcentro``/``blwn``) and compensator."""
    return RTHS_PAPER.get((ground, 'fir' if compensator.startswith('fir') else compensator))
