"""The cost of a bounded gain: FIR designs over a range of ``max_gain`` (``rths design --pareto``).

A bound on the compensator's gain ``|G(f)|`` limits what it does to noise (its peak gain and its
noise gain, the sum of its squared impulse response) and, past some point, costs delay and
tracking error: the passband tolerance relaxes to what the bound allows
(:func:`rths_compensator.design.fir_problem.relaxed_for_gain`). :func:`pareto_front` designs the
FIR of a spec at each bound and reports both sides of the trade-off as the design report
predicts them on the model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rths_compensator.design.compensator_design import CompensatorError
from rths_compensator.registry import CompensatorSpec, build_design

DEFAULT_FACTORS = (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001)
"""Bounds as fractions of the unbounded design's peak gain, when none are given."""
BAND_HZ = 20
"""The input band the delay and RMS error are reported over (``predicted_*_0_20hz``)."""


@dataclass(frozen=True, kw_only=True)
class ParetoPoint:
    """One design of the front (``max_gain`` 0: unbounded); ``refused`` holds the reason."""

    max_gain: float
    peak_gain: float | None = None
    noise_gain: float | None = None
    epsilon_reached: float | None = None
    delay_ms: float | None = None
    rms_error_pct: float | None = None
    refused: str = ''

    def row(self) -> dict[str, Any]:
        """The point as a CSV row."""
        return asdict(self)


def pareto_front(
    spec: CompensatorSpec,
    *,
    rate_hz: float,
    bounds: Sequence[float] | None = None,
    base_dir: Path | None = None,
) -> list[ParetoPoint]:
    """The FIR of ``spec`` unbounded and at each bound, with what each costs and gives.

    Bounds default to ``DEFAULT_FACTORS`` of the unbounded design's peak gain. Each point holds
    the peak gain, noise gain, tolerance reached, and predicted delay and RMS error over
    0-20 Hz; a refused bound holds the reason.

    Raises:
        CompensatorError: ``spec`` is not an FIR, or its unbounded design is refused.

    """
    if spec.type != 'fir':
        msg = f'pareto: only an FIR design has a gain bound, not {spec.type}'
        raise CompensatorError(msg)
    values = dict(spec.values)
    free = build_design(
        CompensatorSpec.of('fir', **(values | {'max_gain': 0.0})),
        rate_hz=rate_hz,
        base_dir=base_dir,
    )
    unbounded = float(free.report['compensator_peak_gain'])
    chosen = list(bounds) if bounds else [unbounded * f for f in DEFAULT_FACTORS[1:]]
    points = [_point(0.0, free.report, float(values['epsilon']))]
    for bound in chosen:
        try:
            design = build_design(
                CompensatorSpec.of('fir', **(values | {'max_gain': float(bound)})),
                rate_hz=rate_hz,
                base_dir=base_dir,
            )
        except CompensatorError as err:
            points.append(ParetoPoint(max_gain=float(bound), refused=str(err)))
            continue
        points.append(_point(float(bound), design.report, float(values['epsilon'])))
    return points


def _point(bound: float, report: dict[str, Any], epsilon: float) -> ParetoPoint:
    return ParetoPoint(
        max_gain=bound,
        peak_gain=float(report['compensator_peak_gain']),
        noise_gain=float(report['noise_gain']),
        epsilon_reached=float(report['optimisation'].get('epsilon_reached', epsilon)),
        delay_ms=float(report[f'predicted_delay_ms_0_{BAND_HZ}hz']),
        rms_error_pct=float(report[f'predicted_rms_error_pct_0_{BAND_HZ}hz']),
    )


def plot_front(fronts: dict[str, list[ParetoPoint]], path: Path) -> None:
    """Delay and RMS error against peak gain and noise gain, one curve per front."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for label, points in fronts.items():
        made = [p for p in points if not p.refused]
        for row, (metric, unit) in enumerate((('delay_ms', 'ms'), ('rms_error_pct', '%'))):
            for col, gain in enumerate(('peak_gain', 'noise_gain')):
                ax = axes[row, col]
                ax.semilogx(
                    [getattr(p, gain) for p in made],
                    [getattr(p, metric) for p in made],
                    'o-',
                    label=label,
                )
                ax.set_xlabel(gain.replace('_', ' '))
                ax.set_ylabel(f'{metric.split("_")[0]} 0-{BAND_HZ} Hz ({unit})')
                ax.grid(alpha=0.3, which='both')
    axes[0, 0].legend()
    fig.suptitle('FIR: the cost of a bounded gain (predicted on the model)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
