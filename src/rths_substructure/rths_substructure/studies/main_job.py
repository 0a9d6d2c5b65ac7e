"""The main job (``make run``): from an uncharacterised actuator to a compensated RTHS.

1. Characterise the simulated actuator (Section 4): the BLWN campaign of
   ``config/identify_model2.yaml`` in process, 841 ARX models, BIC.
2. Design the FIR compensator from the identified model: LS, n = 200, f_c = 32 Hz.
3. Run the El Centro RTHS of the paper's frame (Section 6) through the node graph without
   compensation and with the new design, recorded and analysed.
4. Print the comparison beside the paper's figures and write one report with Fig. 9.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from rths_compensator.design.compensator_design import write_design
from rths_compensator.registry import CompensatorSpec, build_design

if TYPE_CHECKING:
    from rths_substructure.analysis.results import RunAnalysis

IDENTIFY_CONFIG = 'identify_model2.yaml'
RTHS_CONFIG = 'rths_elcentro.yaml'
FIR: dict[str, Any] = {
    'scheme': 'ls',
    'n_taps': 200,
    'fc_hz': 32.0,
    'epsilon': 0.005,
}
"""The compensator of ``config/rths_elcentro_fir.yaml``, designed from the new model."""


def identify(config_dir: Path, out: Path, *, progress: Callable[[str], None]) -> tuple[Path, str]:
    """Step 1: the identified model file, and a line saying what was identified."""
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.studies.characterisation import campaign_of, characterise, run_in_process
    from rths_substructure.studies.identification import report_identification

    experiment = load_experiment(config_dir / IDENTIFY_CONFIG)
    campaign = campaign_of(experiment)
    data = run_in_process(experiment, campaign, progress=progress)
    start = time.perf_counter()
    result = characterise(data, campaign)
    model_file = out / 'model' / 'identified.yaml'
    report_identification(
        result,
        model_file,
        out / 'model' / 'report',
        true_plant=experiment.actuator.plant,
        seconds=time.perf_counter() - start,
    )
    m = result.identification.model
    return (
        model_file,
        f'identified ARX (na={m.na}, nb={m.nb}) in {time.perf_counter() - start:.1f} s',
    )


def rths_configs(config_dir: Path, design_file: Path, out: Path) -> dict[str, Path]:
    """Step 3's two experiment files: El Centro without and with the new design."""
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import write_run_config

    base = out / 'configs'
    base.mkdir(parents=True, exist_ok=True)
    configs = {'none': base / 'elcentro_none.yaml', 'fir': base / 'elcentro_fir.yaml'}
    experiment = load_experiment(config_dir / RTHS_CONFIG)
    write_run_config(experiment, configs['none'])
    write_run_config(experiment, configs['fir'])
    doc = yaml.safe_load(configs['fir'].read_text(encoding='utf-8'))
    doc['compensator'] = {
        'ros__parameters': {'type': 'file', 'design_file': str(design_file.resolve())}
    }
    configs['fir'].write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return configs


def run_main_job(
    config_dir: Path,
    out: Path,
    *,
    domain_id: int | None = None,
    say: Callable[[str], None] = print,
    progress: Callable[[str], None] = lambda _: None,
) -> dict[str, Any]:
    """Run the four steps; return each run's analysis and where the report is."""
    from rths_substructure.analysis.plots import rths_time_histories
    from rths_substructure.analysis.report import paper_comparison
    from rths_substructure.analysis.run import analyze_run, format_table, loop_arrays, read_run
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import run_experiment

    start = time.perf_counter()
    say('1/4 characterising the simulated actuator (BLWN campaign, in process)')
    model_file, line = identify(config_dir, out, progress=progress)
    say(f'    {line}: {model_file}')
    say('2/4 designing the FIR compensator (LS, n = 200, fc = 32 Hz, epsilon 0.005)')
    spec = CompensatorSpec.of('fir', **FIR, model_file=str(model_file))
    design = build_design(spec, rate_hz=1024.0)
    design_file = out / 'design' / 'fir_ls_n200_fc32.yaml'
    write_design(design_file, design)
    say(
        f'    predicted delay 0-10 Hz {design.report["predicted_delay_ms_0_10hz"]:.2f} ms, '
        f'stopband peak |T G| {design.report["compensated_peak_gain"]:.1f}: {design_file}'
    )
    analyses: dict[str, RunAnalysis] = {}
    arrays: dict[str, dict[str, Any]] = {}
    configs = rths_configs(config_dir, design_file, out)
    for i, (kind, config) in enumerate(configs.items(), start=3):
        what = 'without compensation' if kind == 'none' else 'with the FIR compensator'
        say(f'{i}/4 El Centro RTHS {what}, through the node graph')
        result = run_experiment(
            load_experiment(config), out / f'elcentro_{kind}', domain_id=domain_id, say=say
        )
        run = read_run(result.bag)
        analyses[kind] = analyze_run(run).with_launch(fault=result.fault)
        arrays[kind] = loop_arrays(run)
    figure = out / 'fig9_time_histories.png'
    reference = arrays['none']
    rths_time_histories(
        figure,
        rate_hz=1024.0,
        runs={
            'no compensation': (arrays['none']['displacement'], arrays['none']['force']),
            'FIR LS n=200 fc=32 Hz': (arrays['fir']['displacement'], arrays['fir']['force']),
        },
        reference=(reference['reference_displacement'], reference['reference_force']),
        title='El Centro 0.033 g: RTHS at the interface DOF against the whole frame',
    )
    tables = [format_table(a) for a in analyses.values()]
    comparison = [c for a in analyses.values() for c in paper_comparison(a)]
    report = out / 'report.md'
    report.write_text(
        '\n'.join(
            [
                '# rths main job: characterise, identify, design, RTHS',
                '',
                f'- identified model: `{model_file}` ({line}); report `model/report/report.md`',
                f'- FIR design: `{design_file}`',
                *[f'- {kind}: `{out / f"elcentro_{kind}"}`' for kind in configs],
                '',
                '```',
                *tables,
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
    return {
        'analyses': analyses,
        'tables': tables,
        'comparison': comparison,
        'report': report,
        'seconds': time.perf_counter() - start,
        'complete': all(a.complete and not a.fault for a in analyses.values()),
    }
