"""A benchmark's run through the node graph: composed or as processes, its bag or the logs."""

from __future__ import annotations

from pathlib import Path

from rths_substructure.experiment.config import Experiment
from rths_substructure.graph.launch import run_experiment


def log_tails(out_dir: Path, lines: int = 30) -> str:
    """The last lines of each node's log of a failed run (its folder goes with the bench's)."""
    return ''.join(
        f'\n--- {log.name}\n' + '\n'.join(log.read_text(errors='replace').splitlines()[-lines:])
        for log in sorted((out_dir / 'logs').glob('*.log'))
    )


def run_through_graph(
    experiment: Experiment, out_dir: Path, *, path: str, domain_id: int | None, label: str
) -> Path:
    """Run ``experiment`` composed or as processes (``path``); its bag, or raise with the logs."""
    result = run_experiment(
        experiment,
        out_dir,
        domain_id=domain_id,
        compose=path == 'composed',
        say=lambda _: None,
    )
    if not result.ok:
        why = result.fault or f'substructure code {result.substructure_code}'
        msg = f'bench {label} ({path}): {why}{log_tails(result.out_dir)}'
        raise RuntimeError(msg)
    return result.bag
