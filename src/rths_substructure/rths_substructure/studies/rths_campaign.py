"""The paper's RTHS campaign (Section 6.2, Figs. 10-12): every compensator under two motions.

El Centro (0.033 g) and BLWN (0-20 Hz, 0.013 g) ground motions on the paper's frame, each run
without compensation, with the FIR compensators (LS, WLS, MM; f_c = 32 Hz; n = 75 to 400), the
model-based feedforward compensators (alpha = 5, 7, 10 on Models #1 and #2), NPZ-Ignore, ZMETC
and ZPETC. Each compensator is designed once (in worker processes) from the identified model;
each test runs in process by default (the cores the nodes run, in worker processes) or through
the node graph, one recorded test at a time. Per test: delay (Eq. 17), RMS error (Eq. 18) and
RTHS error (Eq. 19) against the reference simulation of the whole frame.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from rths_compensator.design.compensator_design import CompensatorDesign, write_design
from rths_compensator.parameters import AS_GIVEN
from rths_compensator.registry import CompensatorSpec, study_variants
from rths_compensator.runtime.compensator import Compensator
from rths_msgs_py.files import load_yaml
from rths_substructure.studies.executor import Executor, LocalExecutor
from rths_substructure.studies.sweep import design_all

GROUND_MOTIONS: dict[str, str] = {'elcentro': 'rths_elcentro.yaml', 'blwn': 'rths_blwn.yaml'}
"""The study's two motions and the experiment files (under ``config/``) that describe them."""
METRICS = ('delay_ms', 'rmse_percent', 'rmse_rths_percent')


def study_specs(model_file: Path, *, epsilon: float) -> list[tuple[str, CompensatorSpec]]:
    """Every compensator of the campaign, labelled: each registered type's ``rths`` variants."""
    return study_variants('rths', common={'model_file': str(model_file), 'epsilon': epsilon})


@dataclass(frozen=True, kw_only=True)
class StudyRow:
    """One compensator's results under each ground motion (``None`` where it did not run)."""

    label: str
    spec: CompensatorSpec
    design_error: str = ''
    results: dict[str, dict[str, Any]] = field(default_factory=dict)


@lru_cache(maxsize=4)
def _experiment(path: str) -> Any:
    from rths_substructure.experiment.config import load_experiment

    return load_experiment(Path(path))


def _run_in_process(job: tuple[str, str, str, CompensatorDesign]) -> tuple[str, str, dict]:
    """One test in this (worker) process: the experiment's loop with another compensator."""
    from rths_actuator_sim.parameters import build_simulator
    from rths_substructure.analysis.run import tracking_metrics
    from rths_substructure.experiment.in_process import run_structure

    label, ground, config, design = job
    exp = _experiment(config)
    record = run_structure(
        exp.plan.setup.substructure(),
        compensator=Compensator(design),
        actuator=build_simulator(exp.parameters['actuator_sim'], base_dir=exp.path.parent),
    )
    metrics = tracking_metrics(
        record.desired,
        record.displacement,
        rate_hz=exp.rate_hz,
        band_hz=exp.plan.band_hz,
        reference=exp.plan.reference.displacement[: record.steps],
    ).as_json()
    metrics['steps'] = record.steps
    metrics['outcome'] = (
        f'trip: {record.trip.reason}' if record.trip else record.error or 'finished'
    )
    return label, ground, metrics


def _run_through_graph(
    label: str, ground: str, config: Path, design: CompensatorDesign, work: Path
) -> dict[str, Any]:
    """One recorded test through the node graph, the compensator from a design file."""
    import yaml

    from rths_substructure.analysis.run import analyze_run
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import run_experiment, write_run_config
    from rths_substructure.recording.recorded_run import read_run

    folder = work / ground / label
    design_file = folder / 'design.yaml'
    write_design(design_file, design)
    test_file = folder / 'test.yaml'
    write_run_config(load_experiment(config), test_file)
    doc = load_yaml(test_file.read_text(encoding='utf-8'))
    doc['compensator'] = {
        # judged as given, as in process: no gain guard
        'ros__parameters': {
            'type': 'file',
            'design_file': str(design_file.resolve()),
            **AS_GIVEN,
        }
    }
    test_file.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    result = run_experiment(load_experiment(test_file), folder / 'run', say=lambda _: None)
    analysis = analyze_run(read_run(result.bag))
    (segment,) = analysis.segments[:1]
    metrics: dict[str, Any] = {k: segment.metrics.value(k) for k in METRICS}
    metrics['steps'] = analysis.steps_run
    metrics['outcome'] = analysis.outcome if not result.fault else f'fault: {result.fault}'
    metrics['bag'] = str(result.bag)
    return metrics


def run_study(
    config_dir: Path,
    model_file: Path,
    *,
    epsilon: float = 0.005,
    graph: bool = False,
    work: Path | None = None,
    executor: Executor | None = None,
    only: set[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[StudyRow]:
    """Design every compensator, then run it under each ground motion.

    Args:
        config_dir: Folder of the experiment files named in :data:`GROUND_MOTIONS`.
        model_file: Identified model the discrete compensators are designed from.
        epsilon: Tolerance of the FIR designs.
        graph: Run each test through the node graph (recorded) instead of in process.
        work: Folder for the graph runs' bags and designs.
        executor: Where the designs and the in-process tests run (default: two local worker
            processes).
        only: Labels of the compensators to run (default: all of :func:`study_specs`).
        progress: Called once per design and once per test.

    """
    jobs = [j for j in study_specs(model_file, epsilon=epsilon) if only is None or j[0] in only]
    configs = {g: config_dir / name for g, name in GROUND_MOTIONS.items()}
    rate = _experiment(str(configs['elcentro'])).rate_hz
    executor = executor or LocalExecutor(workers=2)
    designs = design_all(jobs, rate_hz=rate, executor=executor, progress=progress)
    results: dict[str, dict[str, dict[str, Any]]] = {label: {} for label, _ in jobs}
    tests = [
        (label, ground, str(configs[ground]), designs[label][0])
        for label, _ in jobs
        for ground in GROUND_MOTIONS
        if designs[label][0] is not None
    ]
    if graph:
        for label, ground, config, design in tests:
            results[label][ground] = _run_through_graph(
                label, ground, Path(config), design, work or Path('runs/study')
            )
            if progress:
                progress(f'{ground} {label}')
    else:
        done = executor.map(
            _run_in_process,
            tests,
            progress=(lambda r: progress(f'{r[1]} {r[0]}')) if progress else None,
        )
        for label, ground, metrics in done:
            results[label][ground] = metrics
    return [
        StudyRow(label=label, spec=spec, design_error=designs[label][1], results=results[label])
        for label, spec in jobs
    ]


def write_tables(rows: list[StudyRow], out: Path) -> None:
    """``rths_study.csv`` (one line per compensator and motion) and ``rths_study.md``."""
    from rths_substructure.analysis.paper import rths_paper_row

    out.mkdir(parents=True, exist_ok=True)
    with (out / 'rths_study.csv').open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['compensator', 'ground', *METRICS, 'steps', 'outcome'])
        for row in rows:
            for ground in GROUND_MOTIONS:
                r = row.results.get(ground)
                if r is None:
                    writer.writerow([row.label, ground, '', '', '', 0, row.design_error])
                else:
                    writer.writerow(
                        [row.label, ground, *(r.get(m) for m in METRICS), r['steps'], r['outcome']]
                    )
    head = ['compensator']
    for ground in GROUND_MOTIONS:
        head += [f'{ground} delay ms', f'{ground} RMSE %', f'{ground} RTHS %']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + ' --- |' * len(head)]

    def cell(value: Any, spec: str = '.2f') -> str:
        return '-' if value is None else format(value, spec)

    for row in rows:
        cells = [row.label]
        for ground in GROUND_MOTIONS:
            r = row.results.get(ground)
            if r is None:
                cells += ['refused', '', '']
                continue
            ok = r['outcome'] == 'finished'
            cells += [cell(r.get(m)) if ok else r['outcome'] for m in METRICS[:1]]
            cells += [cell(r.get(m)) if ok else '' for m in METRICS[1:]]
        lines.append('| ' + ' | '.join(cells) + ' |')
        for kind in ('none', 'fir-ls-n200'):
            if row.label != kind:
                continue
            paper = ['paper (' + ('no compensation' if kind == 'none' else 'FIR LS/WLS') + ')']
            for ground in GROUND_MOTIONS:
                p = rths_paper_row(ground, kind) or {}
                fir = kind != 'none'
                paper += [
                    (('< ' if m == 'delay_ms' else '~ ') if fir else '') + cell(p[m], 'g')
                    if m in p
                    else '-'
                    for m in METRICS
                ]
            lines.append('| ' + ' | '.join(paper) + ' |')
    refused = [r for r in rows if r.design_error]
    if refused:
        lines += ['', 'Refused designs:', *[f'- {r.label}: {r.design_error}' for r in refused]]
    (out / 'rths_study.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')


def write_figures(rows: list[StudyRow], out: Path) -> None:
    """Figs. 10-12: delay, RMS error and RTHS error of every compensator, per motion."""
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from rths_substructure.analysis.paper import rths_paper_row

    titles = {
        'delay_ms': ('fig10_delay.png', 'delay (ms), Eq. 17'),
        'rmse_percent': ('fig11_rmse.png', 'RMS error (%), Eq. 18'),
        'rmse_rths_percent': ('fig12_rmse_rths.png', 'RTHS error (%), Eq. 19'),
    }
    labels = [r.label for r in rows]
    for metric, (name, ylabel) in titles.items():
        fig, axes = plt.subplots(2, 1, figsize=(12, 8), sharex=True)
        for ax, ground in zip(axes, GROUND_MOTIONS, strict=True):
            values = []
            for r in rows:
                res = r.results.get(ground)
                ok = (
                    res is not None and res['outcome'] == 'finished' and res.get(metric) is not None
                )
                values.append(res[metric] if ok else np.nan)  # type: ignore[index]
            x = np.arange(len(rows))
            colours = ['tab:gray' if lab == 'none' else 'tab:blue' for lab in labels]
            ax.bar(x, values, color=colours)
            for i, v in enumerate(values):
                if not np.isfinite(v):
                    ax.text(i, 0, 'x', ha='center', va='bottom', color='r')
            for kind, style in (('none', 'k--'), ('fir-ls-n200', 'g:')):
                paper = (rths_paper_row(ground, kind) or {}).get(metric)
                if paper is not None:
                    what = 'no compensation' if kind == 'none' else 'FIR (LS/WLS)'
                    ax.axhline(paper, color=style[0], ls=style[1:], lw=1, label=f'paper, {what}')
            if metric == 'delay_ms':
                ax.axhline(0.0, color='k', lw=0.5)
            ax.set_ylabel(ylabel)
            ax.set_title('El Centro, 0.033 g' if ground == 'elcentro' else 'BLWN 0-20 Hz, 0.013 g')
            ax.grid(True, axis='y', alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        axes[-1].set_xticks(np.arange(len(rows)), labels, rotation=90)
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
