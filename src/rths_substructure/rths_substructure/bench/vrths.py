"""``rths bench vrths``: one vRTHS trial at 4096 Hz in process, against real time."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def bench_vrths(
    *, config_dir: Path, data_dir: Path, work: Path | None = None, graph: bool = True
) -> dict[str, float]:
    """One nominal trial of the vRTHS benchmark (case 1, El Centro, the sample controller).

    Timed in process and, with ``graph``, through the node graph (lock-step, loop nodes
    composed; the run folder under ``work``). The figure is the ratio of the record's length to
    the wall time of the trial (above 1: faster than real time). Returns the seconds of each
    and their ratios.
    """
    from rths_compensator.registry import CompensatorSpec
    from rths_substructure.studies.vrths import (
        RATE_HZ,
        TrialSpec,
        design_for,
        run_trial,
        run_trial_graph,
    )

    spec = CompensatorSpec.of('sample')
    design = design_for('sample', spec)
    start = time.perf_counter()
    result = run_trial(TrialSpec(case=1), design=design, config_dir=config_dir, data_dir=data_dir)
    seconds = time.perf_counter() - start
    record_s = result.steps / RATE_HZ
    print(f'vRTHS benchmark, one trial at {RATE_HZ:g} Hz ({result.steps} steps, {record_s:.1f} s):')
    print(f'  in process: {seconds:.2f} s, {record_s / seconds:.2f} x real time')
    out = {'trial_s': seconds, 'record_s': record_s, 'x_real_time': record_s / seconds}
    if not graph:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        folder = (work or Path(tmp)) / 'vrths_graph_trial'
        start = time.perf_counter()
        through = run_trial_graph(
            TrialSpec(case=1),
            compensator=spec,
            config_dir=config_dir,
            data_dir=data_dir,
            out_dir=folder,
        )
        graph_s = time.perf_counter() - start
    same = (
        through.criteria is not None
        and result.criteria is not None
        and through.criteria.as_json() == result.criteria.as_json()
    )
    print(
        f'  through the node graph (lock-step, composed, with start-up): {graph_s:.2f} s, '
        f'{record_s / graph_s:.2f} x real time, {seconds and graph_s / seconds:.1f} x the '
        f'in-process trial; J1-J9 {"equal" if same else "DIFFER"}'
    )
    return out | {'graph_s': graph_s, 'graph_x_real_time': record_s / graph_s}
