"""Figures of the reports (matplotlib, written as PNG; no screen needed)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib as mpl

mpl.use('Agg')
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt


def bode_comparison(
    path: Path,
    freqs_hz: npt.ArrayLike,
    curves: Mapping[str, npt.ArrayLike],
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


KIP_PER_IN = 4448.2216152605 / 0.0254
"""1 kip/in in N/m."""


def fitted_stiffness(displacement: npt.ArrayLike, force: npt.ArrayLike) -> float:
    """Least-squares slope of force against displacement (N/m), as Fig. 9(d)'s line."""
    x = np.asarray(displacement, dtype=float)
    f = np.asarray(force, dtype=float)
    ok = np.isfinite(x) & np.isfinite(f)
    design = np.column_stack([x[ok], np.ones(ok.sum())])
    slope, _ = np.linalg.lstsq(design, f[ok], rcond=None)[0]
    return float(slope)


def rths_time_histories(
    path: Path,
    *,
    rate_hz: float,
    runs: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]],
    reference: tuple[npt.ArrayLike, npt.ArrayLike],
    title: str = '',
) -> None:
    """Fig. 9: restoring force (a), displacement (b), a zoom (c), force against displacement (d).

    Args:
        path: PNG to write.
        rate_hz: Loop rate.
        runs: ``label -> (measured displacement m, measured force N)`` per RTHS run.
        reference: The reference's interface displacement and force.
        title: Figure title.

    """
    ref_x, ref_f = (np.asarray(v, dtype=float) for v in reference)
    t = np.arange(ref_x.size) / rate_hz
    peak = int(np.nanargmax(np.abs(ref_x)))
    zoom = (t >= t[peak] - 0.3) & (t <= t[peak] + 0.3)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    (ax_f, ax_x), (ax_z, ax_fx) = axes
    ax_f.plot(t, ref_f / 1e3, 'k', lw=1.2, label='reference (whole frame)')
    ax_x.plot(t, ref_x * 1e3, 'k', lw=1.2, label='reference (whole frame)')
    ax_z.plot(t[zoom], ref_x[zoom] * 1e3, 'k', lw=1.6, label='reference (whole frame)')
    for label, (x, f) in runs.items():
        xs, fs = np.asarray(x, dtype=float), np.asarray(f, dtype=float)
        n = min(xs.size, t.size)
        ax_f.plot(t[:n], fs[:n] / 1e3, lw=0.8, label=label)
        ax_x.plot(t[:n], xs[:n] * 1e3, lw=0.8, label=label)
        zn = zoom[:n]
        ax_z.plot(t[:n][zn], xs[:n][zn] * 1e3, lw=1.0, label=label)
        k = fitted_stiffness(xs[:n], fs[:n])
        ax_fx.plot(
            xs[:n] * 1e3,
            fs[:n] / 1e3,
            lw=0.6,
            label=f'{label}: {k / 1e3:.0f} kN/m ({k / KIP_PER_IN:.2f} kips/in)',
        )
    ax_f.set(xlabel='time (s)', ylabel='restoring force (kN)', title='(a) restoring force')
    ax_x.set(xlabel='time (s)', ylabel='displacement (mm)', title='(b) interface displacement')
    ax_z.set(xlabel='time (s)', ylabel='displacement (mm)', title='(c) zoom at the peak')
    ax_fx.set(
        xlabel='displacement (mm)', ylabel='restoring force (kN)', title='(d) force-displacement'
    )
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def response_with_delay(
    path: Path,
    segments: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]],
    *,
    band_hz: tuple[float, float],
    title: str = '',
) -> None:
    """Fig. 3 from data: measured magnitude, phase and delay (Eq. 17) per frequency.

    Args:
        path: PNG to write.
        segments: ``label -> (frequencies Hz, desired-to-measured response)`` per segment.
        band_hz: The input's band (shaded; the delay is averaged over it).
        title: Figure title.

    """
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 8))
    f_max = 0.0
    for label, (freqs, response) in segments.items():
        f = np.asarray(freqs, dtype=float)
        h = np.asarray(response)
        keep = (f > 0) & (f <= max(2 * band_hz[1], 2.0))
        f_max = max(f_max, float(f[keep].max()))
        phase = np.unwrap(np.angle(h[keep]))
        axes[0].plot(f[keep], 20 * np.log10(np.abs(h[keep])), '.-', ms=3, label=label)
        axes[1].plot(f[keep], np.degrees(phase), '.-', ms=3)
        axes[2].plot(f[keep], -1e3 * phase / (2 * np.pi * f[keep]), '.-', ms=3)
    for ax in axes:
        ax.axvspan(band_hz[0], band_hz[1], color='0.9', zorder=0)
        ax.grid(True, alpha=0.3)
    axes[2].axhline(1.0, color='k', ls='--', lw=0.8)
    axes[0].set_ylabel('magnitude (dB)')
    axes[1].set_ylabel('phase (deg)')
    axes[2].set_ylabel('delay (ms), Eq. 17')
    axes[2].set_xlabel('frequency (Hz)')
    axes[0].legend(fontsize=8)
    axes[0].set_title(title or 'measured response, desired to measured displacement')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tracking_time_histories(
    path: Path,
    *,
    rate_hz: float,
    desired: npt.ArrayLike,
    measured: npt.ArrayLike,
    switches: list[int] | None = None,
    title: str = '',
) -> None:
    """Fig. 6: desired and measured displacement, whole run and a zoom at the largest peak."""
    d = np.asarray(desired, dtype=float)
    m = np.asarray(measured, dtype=float)
    t = np.arange(d.size) / rate_hz
    peak = int(np.nanargmax(np.abs(d))) if d.size else 0
    zoom = (t >= t[peak] - 0.25) & (t <= t[peak] + 0.25) if d.size else slice(0)
    fig, (ax_all, ax_zoom) = plt.subplots(2, 1, figsize=(10, 7))
    ax_all.plot(t, d * 1e3, 'k', lw=0.8, label='desired')
    ax_all.plot(t, m * 1e3, lw=0.8, label='measured')
    for step in switches or []:
        ax_all.axvline(step / rate_hz, color='r', ls=':', lw=1)
    ax_zoom.plot(t[zoom], d[zoom] * 1e3, 'k.-', ms=3, label='desired')
    ax_zoom.plot(t[zoom], m[zoom] * 1e3, '.-', ms=3, label='measured')
    ax_all.set(xlabel='time (s)', ylabel='displacement (mm)', title=title or 'time history')
    ax_zoom.set(xlabel='time (s)', ylabel='displacement (mm)', title='zoom at the largest peak')
    for ax in (ax_all, ax_zoom):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def hysteresis(
    path: Path,
    *,
    curves: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]],
    title: str = '',
) -> None:
    """Responses of the numerical substructure against each other, one panel per pair.

    Args:
        path: PNG to write.
        curves: ``"y against x" -> (x, y)`` (the recorded responses, SI).
        title: Figure title.

    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(5.5 * len(curves), 4.5), squeeze=False)
    for ax, (label, (x, y)) in zip(axes[0], curves.items(), strict=True):
        y_name, _, x_name = label.partition(' against ')
        ax.plot(np.asarray(x, dtype=float), np.asarray(y, dtype=float), lw=0.8, label=label)
        ax.set_xlabel(x_name)
        ax.set_ylabel(y_name)
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
