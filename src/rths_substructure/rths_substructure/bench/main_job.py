"""``rths bench main``: the main job's stages beside the seconds of test they simulate."""

from __future__ import annotations

import tempfile
from pathlib import Path


def bench_main(*, domain_id: int | None = None) -> list[dict[str, float | str]]:
    """The main job (``rths main``) in a scratch folder: each stage beside the test it simulates.

    A stage that simulates (the characterisation's tests, the RTHS runs) is printed with the
    seconds of test it covered and their ratio to its wall time; the whole job beside the sum.
    """
    from rths_substructure.studies.main_job import run_main_job

    with tempfile.TemporaryDirectory(prefix='rths-bench-main-') as tmp:
        result = run_main_job(
            Path('config'), Path(tmp) / 'main', domain_id=domain_id, say=lambda _: None
        )
    simulated = sum(stage.simulated_s for stage in result.stages)
    print('main job (rths main), each stage:')
    print(f'  {"stage":<58}{"wall s":>8}{"test s":>9}{"x real time":>13}')
    for stage in result.stages:
        ratio = f'{stage.simulated_s / stage.seconds:>13.1f}' if stage.simulated_s else ''
        test = f'{stage.simulated_s:>9.1f}' if stage.simulated_s else f'{"":>9}'
        print(f'  {stage.name:<58}{stage.seconds:>8.1f}{test}{ratio}')
    print(
        f'  {"the whole job":<58}{result.seconds:>8.1f}{simulated:>9.1f}'
        f'{simulated / result.seconds:>13.1f}'
    )
    if not result.complete:
        print('  (a run did not complete: see its analysis)')
    return [
        {'stage': s.name, 'seconds': s.seconds, 'simulated_s': s.simulated_s} for s in result.stages
    ]
