"""The main job (``make run``): from an uncharacterised actuator to a compensated RTHS.

1. Characterise the simulated actuator (Section 4): the BLWN campaign of
   ``config/identify_model2.yaml`` in process, 841 ARX models, BIC.
2. Design the FIR compensator from the identified model: LS, n = 200, f_c = 32 Hz, the
   paper's design, and the same with its gain bounded by the compensator node's default
   ``gain_limit`` (``max_gain``), the design a lab runs without raising the limit.
3. Run the El Centro RTHS of the paper's frame (Section 6) through the node graph without
   compensation and with each design, and with each design again under 1 um / 10 N sensor
   noise, recorded and analysed; the paper's design runs with the node's limit raised
   explicitly to its peak gain.
4. Print the comparison beside the paper's figures, a row per design (delay, RMS error, RTHS
   error, peak gain, command noise ratio), and write one report with Fig. 9.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import yaml

from rths_compensator.design.compensator_design import CompensatorDesign, peak_gain, write_design
from rths_compensator.parameters import GAIN_LIMIT
from rths_compensator.registry import CompensatorSpec, build_design
from rths_msgs_py.files import load_yaml

if TYPE_CHECKING:
    from rths_substructure.analysis.results import RunAnalysis
    from rths_substructure.experiment.config import Experiment

IDENTIFY_CONFIG = 'identify_model2.yaml'
RTHS_CONFIG = 'rths_elcentro.yaml'
FIR: dict[str, Any] = {
    'scheme': 'ls',
    'n_taps': 200,
    'fc_hz': 32.0,
    'epsilon': 0.005,
}
"""The compensator of ``config/rths_elcentro_fir.yaml``, designed from the new model."""
BOUNDED_FIR: dict[str, Any] = {**FIR, 'max_gain': float(GAIN_LIMIT.default)}
"""The same within the compensator node's default gain limit."""
DESIGNS: dict[str, tuple[dict[str, Any], str]] = {
    'fir': (FIR, "FIR LS n=200 fc=32 Hz (the paper's)"),
    'fir_bounded': (BOUNDED_FIR, f'FIR LS n=200 fc=32 Hz, |G| <= {GAIN_LIMIT.default:g}'),
}
"""Each design of step 2: its parameters and its label."""


@dataclass(frozen=True, kw_only=True)
class Stage:
    """One stage of the main job: its wall time and the seconds of test it simulated."""

    name: str
    seconds: float
    simulated_s: float = 0.0

    def line(self) -> str:
        """``name: wall s`` and, for a simulation, the ratio to the test time it covered."""
        text = f'{self.name}: {self.seconds:.1f} s'
        if self.simulated_s:
            text += (
                f' for {self.simulated_s:.0f} s of test ({self.simulated_s / self.seconds:.1f} x '
                'real time)'
            )
        return text


@dataclass(frozen=True, kw_only=True)
class MainJobResult:
    """What the main job produced: each run's analysis, the printed tables, the stages."""

    analyses: dict[str, RunAnalysis]
    tables: list[str]
    rows: list[str]
    comparison: list[str]
    report: Path
    stages: list[Stage]

    @property
    def seconds(self) -> float:
        """The whole job's wall time."""
        return sum(stage.seconds for stage in self.stages)

    @property
    def complete(self) -> bool:
        """Every run finished with every step and no fault."""
        return all(a.complete and not a.fault for a in self.analyses.values())


def progress_total(config_dir: Path) -> int:
    """How many times :func:`run_main_job` calls its ``progress``.

    Once per characterisation test of the campaign in ``config_dir``.
    """
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.studies.characterisation import campaign_of

    campaign = campaign_of(load_experiment(config_dir / IDENTIFY_CONFIG))
    return sum(1 for _ in campaign.signals())


def identify(
    config_dir: Path, out: Path, *, progress: Callable[[str], None]
) -> tuple[Path, str, list[Stage]]:
    """Step 1: the identified model file, a line saying what was identified, its two stages."""
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.studies.characterisation import campaign_of, characterise, run_in_process
    from rths_substructure.studies.identification import (
        load_report_libraries,
        report_identification,
    )

    start = time.perf_counter()
    experiment = load_experiment(config_dir / IDENTIFY_CONFIG)
    campaign = campaign_of(experiment)
    data = run_in_process(experiment, campaign, progress=progress)
    tests_s = sum(r.u.size / r.rate_hz for r in (*data.estimation, *data.validation))
    tested = Stage(
        name='characterisation (in process)',
        seconds=time.perf_counter() - start,
        simulated_s=tests_s,
    )
    start = time.perf_counter()
    result = characterise(data, campaign, meanwhile=load_report_libraries)
    model_file = out / 'model' / 'identified.yaml'
    report_identification(
        result,
        model_file,
        out / 'model' / 'report',
        true_plant=experiment.actuator.measured_plant,
        seconds=time.perf_counter() - start,
    )
    m = result.identification.model
    identified = Stage(name='identification', seconds=time.perf_counter() - start)
    return (
        model_file,
        f'identified ARX (na={m.na}, nb={m.nb}) in {identified.seconds:.1f} s',
        [tested, identified],
    )


SENSOR_NOISE: dict[str, float | int] = {
    'displacement_std_m': 1e-6,
    'force_std_n': 10.0,
    'seed': 7,
}
"""The sensor noise of the noisy runs: 1 um on the displacement, 10 N on the force."""
RUNS: dict[str, tuple[str | None, bool]] = {
    'none': (None, False),
    'fir': ('fir', False),
    'fir_bounded': ('fir_bounded', False),
    'fir_noise': ('fir', True),
    'fir_bounded_noise': ('fir_bounded', True),
}
"""Step 3's runs: the design each uses (``None``: no compensation) and whether sensors are noisy."""


def rths_configs(
    config_dir: Path, designs: dict[str, tuple[Path, CompensatorDesign]], out: Path
) -> dict[str, Path]:
    """Step 3's experiment files, one per entry of :data:`RUNS`.

    A design above the node's default ``gain_limit`` runs with the limit raised to its peak
    gain, explicitly in its file.
    """
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import write_run_config

    base = out / 'configs'
    base.mkdir(parents=True, exist_ok=True)
    experiment = load_experiment(config_dir / RTHS_CONFIG)
    configs = {}
    for run, (kind, noisy) in RUNS.items():
        configs[run] = base / f'elcentro_{run}.yaml'
        write_run_config(experiment, configs[run])
        doc = load_yaml(configs[run].read_text(encoding='utf-8'))
        if kind is not None:
            design_file, design = designs[kind]
            values: dict[str, Any] = {'type': 'file', 'design_file': str(design_file.resolve())}
            peak, _ = peak_gain(design)
            gain_limit = cast(float, GAIN_LIMIT.default)
            if peak > gain_limit:  # the paper's design: the limit raised, on purpose
                values['gain_limit'] = float(f'{peak * 1.01:.3g}')
            doc['compensator'] = {'ros__parameters': values}
        if noisy:
            actuator = doc.setdefault('actuator_sim', {}).setdefault('ros__parameters', {})
            actuator['noise'] = dict(SENSOR_NOISE)
        configs[run].write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return configs


def _cell(value: float | None, width: int, fmt: str) -> str:
    """A right-aligned table cell, ``-`` where there is no value."""
    return f'{"-":>{width}}' if value is None else f'{value:>{width}{fmt}}'


def design_rows(
    analyses: dict[str, RunAnalysis], designs: dict[str, tuple[Path, CompensatorDesign]]
) -> list[str]:
    """A row per RTHS: delay, RMS error, RTHS error, peak gain, command noise ratio."""
    lines = [
        f'{"run":<19}{"delay ms":>10}{"RMS %":>8}{"RTHS %":>8}{"peak |G|":>11}'
        f'{"cmd noise ratio":>17}{"above Hz":>10}'
    ]
    for run, analysis in analyses.items():
        if not analysis.segments:  # nothing ran (a launch fault): a row that says so
            lines.append(f'{run:<19}  no steps recorded ({analysis.outcome})')
            continue
        seg = analysis.segments[0]
        m = seg.metrics
        kind = RUNS[run][0]
        peak = peak_gain(designs[kind][1])[0] if kind is not None else 1.0
        noise = seg.command_noise
        lines.append(
            f'{run:<19}{_cell(m.delay_ms, 10, ".2f")}{_cell(m.rmse_percent, 8, ".2f")}'
            f'{_cell(m.rmse_rths_percent, 8, ".2f")}{peak:>11.4g}'
            f'{_cell(noise.ratio if noise else None, 17, ".4g")}'
            f'{_cell(noise.above_hz if noise else None, 10, ".3g")}'
        )
    return lines


def comparison_lines(analyses: dict[str, RunAnalysis]) -> list[str]:
    """The comparison with the paper, each line named by its run.

    Four runs use the FIR (the paper's and the bounded design, each also with sensor noise):
    the compensator's type alone would label them all ``fir``.
    """
    from rths_substructure.analysis.report import paper_comparison

    return [f'{run}: {line}' for run, a in analyses.items() for line in paper_comparison(a)]


def _designs(
    config_dir: Path, out: Path, model_file: Path, say: Callable[[str], None]
) -> tuple[dict[str, tuple[Path, CompensatorDesign]], Experiment]:
    """Step 2: both FIR designs with their expected command noise, written; and the RTHS file."""
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.studies.noise_cost import expected_command_noise

    designs: dict[str, tuple[Path, CompensatorDesign]] = {}
    rths_experiment = load_experiment(config_dir / RTHS_CONFIG)
    for kind, (values, label) in DESIGNS.items():
        spec = CompensatorSpec.of('fir', **values, model_file=str(model_file))
        design = build_design(spec, rate_hz=1024.0)
        noise = expected_command_noise(
            design,
            rths_experiment,
            displacement_std_m=float(SENSOR_NOISE['displacement_std_m']),
            force_std_n=float(SENSOR_NOISE['force_std_n']),
        )
        design = replace(
            design, report={**design.report, 'expected_command_noise': noise.as_json()}
        )
        design_file = out / 'design' / f'{kind}_ls_n200_fc32.yaml'
        write_design(design_file, design)
        designs[kind] = (design_file, design)
        r = design.report
        say(
            f'    {label}: predicted delay 0-10 Hz {r["predicted_delay_ms_0_10hz"]:.2f} ms, '
            f'peak |G| {peak_gain(design)[0]:.4g}, stopband peak |T G| '
            f'{r["compensated_peak_gain"]:.1f}, epsilon reached '
            f'{r.get("optimisation", {}).get("epsilon_reached", values["epsilon"]):.3g}: '
            f'{design_file}'
        )
        say(
            f'    expected command noise in the El Centro RTHS for 1 um / 10 N sensor noise: '
            f'{1e6 * noise.command_rms_m:.3g} um rms, {1e6 * noise.command_rms_above_fc_m:.3g} '
            f'um above {noise.above_hz:g} Hz'
        )
    return designs, rths_experiment


def rths_runs(
    configs: dict[str, Path],
    out: Path,
    *,
    domain_id: int | None,
    say: Callable[[str], None],
) -> tuple[dict[str, RunAnalysis], dict[str, dict[str, Any]]]:
    """Step 3: each El Centro RTHS through the graph; its analysis and its signals by name.

    A run's bag is read and analysed on a thread while the next run goes on: its node processes
    work on their own, and the launcher's process is free for the read.
    """
    from concurrent.futures import Future, ThreadPoolExecutor

    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import run_experiment

    analysed: dict[str, Future[tuple[RunAnalysis, dict[str, Any]]]] = {}
    with ThreadPoolExecutor(
        max_workers=1, thread_name_prefix='analysis', initializer=yield_to_the_loop
    ) as pool:
        for i, (name, config) in enumerate(configs.items(), start=1):
            run_kind, noisy = RUNS[name]
            what = 'without compensation' if run_kind is None else f'with {DESIGNS[run_kind][1]}'
            what += ', 1 um / 10 N sensor noise' if noisy else ''
            say(f'3/4 ({i}/{len(configs)}) El Centro RTHS {what}, through the node graph')
            result = run_experiment(
                load_experiment(config), out / f'elcentro_{name}', domain_id=domain_id, say=say
            )
            analysed[name] = pool.submit(_analysed, result.bag, result.fault)
        done = {name: future.result() for name, future in analysed.items()}
    return {n: a for n, (a, _) in done.items()}, {n: s for n, (_, s) in done.items()}


ANALYSIS_NICENESS = 10
"""How much the thread that reads and analyses the previous run gives way to the loop's
processes: its nice value is the launcher's plus this (Linux gives each thread its own)."""


def yield_to_the_loop() -> None:
    """Lower the calling thread's priority (only its own) by :data:`ANALYSIS_NICENESS`.

    The analysis thread of :func:`rths_runs` starts with it, so that the running test's
    processes take the cores first.
    """
    import threading

    if not hasattr(os, 'setpriority'):  # no nice values here: it runs at the usual priority
        return
    thread = threading.get_native_id()
    with contextlib.suppress(OSError):  # not allowed: it runs at the launcher's priority
        own = os.getpriority(os.PRIO_PROCESS, thread)
        os.setpriority(os.PRIO_PROCESS, thread, min(19, own + ANALYSIS_NICENESS))


def _analysed(bag: Path, fault: str) -> tuple[RunAnalysis, dict[str, Any]]:
    """A run's analysis (with the launcher's fault) and its signals, from its bag."""
    from rths_substructure.analysis.run import analyze_run
    from rths_substructure.recording.recorded_run import loop_arrays, read_run

    run = read_run(bag)
    return analyze_run(run).with_launch(fault=fault), loop_arrays(run)


def _report(
    out: Path,
    *,
    model: tuple[Path, str],
    designs: dict[str, tuple[Path, CompensatorDesign]],
    analyses: dict[str, RunAnalysis],
    arrays: dict[str, dict[str, Any]],
) -> tuple[Path, list[str], list[str], list[str]]:
    """Step 4: Fig. 9 and ``report.md``; the report, the tables, the rows, the comparison."""
    from rths_substructure.analysis.plots import rths_time_histories
    from rths_substructure.analysis.run import format_table

    reference = arrays['none']
    rths_time_histories(
        out / 'fig9_time_histories.png',
        rate_hz=1024.0,
        runs={
            'no compensation': (arrays['none']['displacement'], arrays['none']['force']),
            **{
                DESIGNS[kind][1]: (arrays[kind]['displacement'], arrays[kind]['force'])
                for kind in designs
            },
        },
        reference=(reference['reference_displacement'], reference['reference_force']),
        title='El Centro 0.033 g: RTHS at the interface DOF against the whole frame',
    )
    rows = design_rows(analyses, designs)
    tables = [format_table(a) for a in analyses.values()]
    comparison = comparison_lines(analyses)
    model_file, line = model
    report = out / 'report.md'
    report.write_text(
        '\n'.join(
            [
                '# rths main job: characterise, identify, design, RTHS',
                '',
                f'- identified model: `{model_file}` ({line}); report `model/report/report.md`',
                *[f'- {DESIGNS[k][1]}: `{f}`' for k, (f, _) in designs.items()],
                *[f'- {kind}: `{out / f"elcentro_{kind}"}`' for kind in analyses],
                '',
                '```',
                *tables,
                '```',
                '',
                '```',
                *rows,
                '```',
                '',
                *[f'- {c}' for c in comparison],
                '',
                '![Fig. 9](fig9_time_histories.png)',
                '',
            ]
        ),
        encoding='utf-8',
    )
    return report, tables, rows, comparison


def run_main_job(
    config_dir: Path,
    out: Path,
    *,
    domain_id: int | None = None,
    say: Callable[[str], None] = print,
    progress: Callable[[str], None] = lambda _: None,
) -> MainJobResult:
    """Run the four steps; each run's analysis, the tables, the report and the stages' times."""
    say('1/4 characterising the simulated actuator (BLWN campaign, in process)')
    model_file, line, stages = identify(config_dir, out, progress=progress)
    say(f'    {line}: {model_file}')
    start = time.perf_counter()
    say(
        '2/4 designing the FIR compensator (LS, n = 200, fc = 32 Hz, epsilon 0.005), and the '
        f"same with |G| <= {GAIN_LIMIT.default:g} (the node's default gain_limit)"
    )
    designs, rths_experiment = _designs(config_dir, out, model_file, say)
    stages.append(
        Stage(name='designs (two, with their noise)', seconds=time.perf_counter() - start)
    )
    start = time.perf_counter()
    configs = rths_configs(config_dir, designs, out)
    analyses, arrays = rths_runs(configs, out, domain_id=domain_id, say=say)
    stages.append(
        Stage(
            name=f'{len(configs)} RTHS through the graph (with start-up and analysis)',
            seconds=time.perf_counter() - start,
            simulated_s=len(configs) * rths_experiment.plan.steps / rths_experiment.rate_hz,
        )
    )
    start = time.perf_counter()
    report, tables, rows, comparison = _report(
        out, model=(model_file, line), designs=designs, analyses=analyses, arrays=arrays
    )
    stages.append(Stage(name='report and Fig. 9', seconds=time.perf_counter() - start))
    return MainJobResult(
        analyses=analyses,
        tables=tables,
        rows=rows,
        comparison=comparison,
        report=report,
        stages=stages,
    )
