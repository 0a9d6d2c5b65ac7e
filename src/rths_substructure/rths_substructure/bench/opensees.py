"""``rths bench opensees``: a loop step of OpenSees models beside the built-in frame's."""

from __future__ import annotations

import time
from pathlib import Path

from rths_substructure.experiment.config import load_experiment
from rths_substructure.experiment.in_process import SteppedSubstructure

CASES = (
    ('built-in frame (frame file, CR)', 'rths_elcentro_fir.yaml', None),
    ('OpenSees paper frame, CR on its M, C, K', 'rths_elcentro_fir_opensees.yaml', None),
    ('OpenSees paper frame, OpenSees Newmark', 'rths_elcentro_fir_opensees.yaml', 'opensees'),
    ('OpenSees fibre-column frame, Newton x3', 'rths_elcentro_fir_opensees_nonlinear.yaml', None),
)
"""What is timed: label, experiment file, the integrator in its place (``None``: the file's)."""


def _per_step_us(substructure: SteppedSubstructure, steps: int) -> float:
    """The numerical substructure's step, closed with a spring's force, in us."""
    stiffness = 1.403e6  # the paper's test bed
    start = time.perf_counter()
    desired = substructure.desired()
    for _ in range(steps):
        desired = substructure.advance(stiffness * desired)
    return (time.perf_counter() - start) / steps * 1e6


def bench_opensees(*, config_dir: Path, steps: int = 4096) -> dict[str, float]:
    """Each case's loop step (the substructure's part of it), us per step, in this run.

    The El Centro record of the paper's RTHS, its first ``steps`` steps, each closed with the
    test bed's spring force. Returns ``{label: us per step}``.
    """
    import dataclasses

    from rths_substructure.dynamics.opensees_setup import OpenSeesSetup

    results: dict[str, float] = {}
    print(f'numerical substructure step, El Centro, first {steps} steps (us per step):')
    for label, name, integrator in CASES:
        plan = load_experiment(config_dir / name).plan
        setup = plan.setup  # type: ignore[union-attr]
        if integrator is not None and isinstance(setup, OpenSeesSetup):
            setup = dataclasses.replace(setup, integrator=integrator)
        results[label] = _per_step_us(setup.substructure(), min(steps, setup.steps - 1))
    base = results[CASES[0][0]]
    for label, cost in results.items():
        print(f'  {label:<44}{cost:>9.1f}{cost / base:>9.1f} x the built-in frame')
    return results
