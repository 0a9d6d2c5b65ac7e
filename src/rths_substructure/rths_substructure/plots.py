"""Figures of the reports (matplotlib, written as PNG; no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl

mpl.use('Agg')
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt


def bode_comparison(
    path: Path,
    freqs_hz: npt.ArrayLike,
    curves: dict[str, npt.ArrayLike],
    *,
    measured: npt.ArrayLike | None = None,
    f_max: float = 128.0,
    title: str = '',
) -> None:
    """Magnitude and phase of several responses over a measured one."""
    f = np.asarray(freqs_hz, dtype=float)
    keep = (f > 0) & (f <= f_max)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    if measured is not None:
        h = np.asarray(measured)[keep]
        ax_m.plot(f[keep], 20 * np.log10(np.abs(h)), 'k.', ms=3, label='measured (H1)')
        ax_p.plot(f[keep], np.degrees(np.unwrap(np.angle(h))), 'k.', ms=3)
    for label, values in curves.items():
        h = np.asarray(values)[keep]
        ax_m.plot(f[keep], 20 * np.log10(np.abs(h)), label=label)
        ax_p.plot(f[keep], np.degrees(np.unwrap(np.angle(h))))
    ax_m.set_ylabel('magnitude (dB)')
    ax_p.set_ylabel('phase (deg)')
    ax_p.set_xlabel('frequency (Hz)')
    ax_m.legend(fontsize=8)
    for ax in (ax_m, ax_p):
        ax.grid(True, alpha=0.3)
    if title:
        ax_m.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def order_histogram(path: Path, histogram: dict[tuple[int, int], int], *, title: str = '') -> None:
    """How often each (na, nb) won the BIC selection, as an (na, nb) map."""
    grid = np.zeros((29, 29))
    for (na, nb), count in histogram.items():
        grid[na - 1, nb - 1] = count
    fig, ax = plt.subplots(figsize=(6, 5))
    image = ax.imshow(grid, origin='lower', extent=(0.5, 29.5, 0.5, 29.5), cmap='viridis')
    fig.colorbar(image, ax=ax, label='validation sets won')
    ax.set_xlabel('nb (zeros + 1)')
    ax.set_ylabel('na (poles)')
    ax.set_title(title or 'BIC winners')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
