"""``rths identify`` and ``rths table4``: characterising the plant, in files and reports."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rths_compensator.design.compensators import Compensator, CompensatorSpec, build_design
from rths_compensator.design.fir_problem import DEFAULT_EPSILON
from rths_compensator.identification.arx_fit import write_model
from rths_compensator.metrics import (
    estimate_frequency_response,
    fitted_line_delay,
    mean_delay,
    relative_rms_error,
)
from rths_msgs_py.errors import ExitCode
from rths_msgs_py.models.plants import MODEL_1, MODEL_2, discretise
from rths_substructure.analysis.paper import TABLE4_UNCOMPENSATED
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
from rths_substructure.studies.characterisation import (
    Campaign,
    CampaignData,
    Characterisation,
    campaign_of,
    characterise,
    records_from_bags,
    run_in_process,
    run_through_graph,
)


def _progress(total: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit='test', file=sys.stderr, disable=None)  # off without a tty


def gather(args: argparse.Namespace) -> tuple[CampaignData, Campaign, Any]:
    """Run (or read) the campaign the argument names; returns data, campaign, experiment."""
    from rths_substructure.experiment.config import load_experiment

    source = Path(args.source)
    if source.is_dir():
        return records_from_bags(source), Campaign(), None
    experiment = load_experiment(source)
    campaign = campaign_of(experiment)
    total = len(list(campaign.signals()))
    bar = _progress(total)
    try:
        if args.graph:
            work = Path(args.work) if args.work else Path(args.out).with_suffix('')
            data = run_through_graph(
                experiment,
                campaign,
                work,
                domain_id=args.domain_id,
                progress=lambda _: bar.update(),
            )
        else:
            data = run_in_process(experiment, campaign, progress=lambda _: bar.update())
    finally:
        bar.close()
    return data, campaign, experiment


def report_identification(
    result: Characterisation, out: Path, report_dir: Path, *, true_plant: Any, seconds: float
) -> list[str]:
    """Write the model file and the report; return the summary lines printed."""
    from rths_substructure.analysis.plots import bode_comparison, order_histogram

    ident = result.identification
    model = ident.model
    b_plus, b_minus = model.split_zeros()
    histogram = [{'na': na, 'nb': nb, 'count': c} for (na, nb), c in ident.histogram.items()]
    f = result.measured.freqs_hz
    band = (f > 0) & (f <= 30)
    measured = result.measured.response
    model_h = model.frequency_response(f)
    fit = {
        'validation_fit_percent': result.validation_fit_percent,
        'max_magnitude_error_percent_0_30hz_vs_measured': float(
            100 * np.max(np.abs(np.abs(model_h[band]) / np.abs(measured[band]) - 1))
        ),
        'max_phase_error_deg_0_30hz_vs_measured': float(
            np.max(np.abs(np.degrees(np.angle(model_h[band] / measured[band]))))
        ),
    }
    write_model(
        out,
        model,
        fit=fit,
        histogram=histogram,
        criterion=result.campaign.criterion,
        continuous_fits={f'{k}_poles': v.as_dict() for k, v in result.fits.items()},
        seconds=seconds,
    )
    report_dir.mkdir(parents=True, exist_ok=True)
    order_histogram(
        report_dir / 'histogram.png',
        ident.histogram,
        title=f'BIC winners over {len(ident.winners)} validation sets',
    )
    curves = {f'ARX na={model.na} nb={model.nb}': model_h}
    for k, v in result.fits.items():
        curves[f'{k}-pole fit'] = discretise(v.plant, rate_hz=model.rate_hz).frequency_response(f)
    if true_plant is not None:
        curves['true plant (simulator)'] = true_plant.frequency_response(f)
    bode_comparison(
        report_dir / 'frequency_response.png',
        f,
        curves,
        measured=measured,
        title='plant: desired to measured displacement',
    )
    lines = [
        f'identified ARX model: na = {model.na}, nb = {model.nb} '
        f'(won {ident.histogram[ident.best]} of {len(ident.winners)} validation sets)',
        'unstable zeros: '
        + (', '.join(f'{z:.4g}' for z in model.zeros[np.abs(model.zeros) >= 1]) or 'none'),
        f'B+* degree {b_plus.size - 1}, B-* degree {b_minus.size - 1}',
        f'validation fit {result.validation_fit_percent:.3f} %; model vs measured 0-30 Hz: '
        f'{fit["max_magnitude_error_percent_0_30hz_vs_measured"]:.3f} % magnitude, '
        f'{fit["max_phase_error_deg_0_30hz_vs_measured"]:.3f} deg phase',
    ]
    if true_plant is not None:
        t = true_plant.frequency_response(f[band])
        mag = 100 * np.max(np.abs(np.abs(model_h[band]) / np.abs(t) - 1))
        ph = np.max(np.abs(np.degrees(np.angle(model_h[band] / t))))
        lines.append(f'model vs true plant 0-30 Hz: {mag:.4f} % magnitude, {ph:.4f} deg phase')
    for k, v in result.fits.items():
        poles = ', '.join(f'{p.real:.2f}{p.imag:+.2f}j' for p in v.poles)
        lines.append(f'{k}-pole fit: poles {poles} rad/s, K = {v.gain:.4g}')
    lines.append(
        'histogram (na, nb: count): '
        + ', '.join(f'({h["na"]},{h["nb"]}): {h["count"]}' for h in histogram[:8])
    )
    text = [
        '# Plant identification',
        '',
        f'- model file: `{out}`',
        f'- identification took {seconds:.1f} s',
        '',
        *[f'- {ln}' for ln in lines],
        '',
        '![BIC histogram](histogram.png)',
        '',
        '![frequency response](frequency_response.png)',
        '',
    ]
    (report_dir / 'report.md').write_text('\n'.join(text), encoding='utf-8')
    return lines


def cmd_identify(args: argparse.Namespace) -> int:
    """``rths identify``."""
    from rths_compensator.identification.arx_fit import IdentificationError
    from rths_substructure.analysis.run import AnalysisError
    from rths_substructure.experiment.config import ExperimentError
    from rths_substructure.studies.characterisation import CampaignError

    try:
        data, campaign, experiment = gather(args)
    except (ExperimentError, CampaignError, AnalysisError, IdentificationError) as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    start = time.perf_counter()
    result = characterise(data, campaign)
    seconds = time.perf_counter() - start
    out = Path(args.out)
    report_dir = Path(args.report) if args.report else out.parent / f'{out.stem}_report'
    true_plant = experiment.actuator.plant if experiment is not None else None
    for line in report_identification(
        result, out, report_dir, true_plant=true_plant, seconds=seconds
    ):
        print(line)
    print(f'model: {out}  report: {report_dir / "report.md"}')
    return ExitCode.OK


def table4_rows(*, duration_s: float = 20.0, seed: int = 1) -> list[dict[str, Any]]:
    """Table 4 in simulation: no compensation, BLWN 0.2 in, Models #1 and #2, in process."""
    from rths_actuator_sim.simulator import ActuatorSimulator, Specimen
    from rths_substructure.experiment.in_process import run_tracking

    rate = 1024.0
    rows = []
    for plant in (MODEL_1, MODEL_2):
        for bw, paper in TABLE4_UNCOMPENSATED.items():
            desired = BandLimitedWhiteNoise(
                bandwidth_hz=bw, peak_m=0.00508, duration_s=duration_s, seed=seed
            ).generate(rate)
            record = run_tracking(
                desired,
                compensator=Compensator(build_design(CompensatorSpec(), rate_hz=rate)),
                actuator=ActuatorSimulator(
                    plant=discretise(plant, rate_hz=rate), specimen=Specimen()
                ),
                rate_hz=rate,
            )
            est = estimate_frequency_response(record.desired, record.displacement, rate_hz=rate)
            rows.append(
                {
                    'model': plant.name,
                    'bandwidth_hz': bw,
                    'delay_ms': 1e3 * mean_delay(est.freqs_hz, est.response, (0.0, bw)),
                    'fitted_delay_ms': 1e3
                    * fitted_line_delay(est.freqs_hz, est.response, (0.0, bw)),
                    'rmse_percent': relative_rms_error(record.displacement, record.desired),
                    'paper': paper,
                }
            )
    return rows


def table4_markdown(rows: list[dict[str, Any]]) -> str:
    """Rows as a Markdown table beside the paper's measured values."""
    lines = [
        '| input | model | delay Eq. 17 (ms) | paper | fitted-line delay (ms) | paper '
        '| RMS error (%) | paper |',
        '| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |',
    ]
    for r in rows:
        p = r['paper']
        lines.append(
            f'| BLWN 0-{r["bandwidth_hz"]:g} Hz | {r["model"]} | {r["delay_ms"]:.1f} | '
            f'{p["delay_ms"]} | {r["fitted_delay_ms"]:.1f} | {p["fitted_delay_ms"]} | '
            f'{r["rmse_percent"]:.1f} | {p["rmse_percent"]} |'
        )
    return '\n'.join(lines)


def cmd_table4(args: argparse.Namespace) -> int:
    """``rths table4``."""
    table = table4_markdown(table4_rows(duration_s=args.duration))
    print(table)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(
            '# Table 4 in simulation (no compensation, BLWN 0.2 in)\n\n' + table + '\n',
            encoding='utf-8',
        )
    return ExitCode.OK


def cmd_sweep(args: argparse.Namespace) -> int:
    """``rths sweep``."""
    from rths_compensator.identification.arx_fit import IdentificationError, read_model
    from rths_substructure.studies.sweep import run_sweep, specs, write_study

    model = Path(args.model)
    try:
        read_model(model)
    except IdentificationError as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    bar = _progress(len(specs(model, epsilon=args.epsilon)))
    start = time.perf_counter()
    try:
        rows = run_sweep(
            model,
            true_plant=args.plant,
            epsilon=args.epsilon,
            duration_s=args.duration,
            progress=lambda _: bar.update(),
        )
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    out = Path(args.out)
    write_study(rows, model, out, true_plant=args.plant)
    refused = [r for r in rows if r.design is None]
    fir_time = sum(r.design_s for r in rows if r.spec.type == 'fir')
    print(
        f'{len(rows)} compensators in {seconds:.1f} s (FIR designs {fir_time:.1f} s); '
        f'{len(refused)} refused'
    )
    for r in refused:
        print(f'  refused {r.label}: {r.error}')
    print(f'tables: {out / "sweep.csv"}, {out / "sweep.md"}; figures in {out}')
    return ExitCode.OK


def add_commands(sub: Any) -> None:
    """Add ``identify`` and ``table4`` to the ``rths`` parser."""
    identify = sub.add_parser('identify', help='characterise the plant: BLWN tests, ARX by BIC')
    identify.add_argument(
        'source',
        help='campaign file (e.g. config/identify_model2.yaml) or '
        'a folder of recorded tests (estimation/*/run/bag, validation/*/...)',
    )
    identify.add_argument('--out', required=True, help='model file to write (YAML)')
    identify.add_argument('--report', help='report folder (default: next to the model file)')
    identify.add_argument(
        '--graph', action='store_true', help='run the tests through the node graph (one bag each)'
    )
    identify.add_argument('--work', help='folder for the tests run through the graph')
    identify.add_argument('--domain-id', type=int, default=None)
    identify.set_defaults(func=cmd_identify)

    sweep = sub.add_parser('sweep', help="the paper's compensator study (72 FIR + baselines)")
    sweep.add_argument('--model', required=True, help='identified model file')
    sweep.add_argument(
        '--plant',
        default='model2',
        choices=('model1', 'model2'),
        help='the simulated actuator (true plant) of the experimental study',
    )
    sweep.add_argument('--epsilon', type=float, default=DEFAULT_EPSILON)
    sweep.add_argument('--duration', type=float, default=20.0, help='length of each test (s)')
    sweep.add_argument('--out', required=True, help='folder for tables and figures')
    sweep.set_defaults(func=cmd_sweep)

    table4 = sub.add_parser('table4', help="the paper's Table 4 in simulation (Models #1, #2)")
    table4.add_argument('--duration', type=float, default=20.0, help='length of each test (s)')
    table4.add_argument('--out', help='write the table to this Markdown file')
    table4.set_defaults(func=cmd_table4)
