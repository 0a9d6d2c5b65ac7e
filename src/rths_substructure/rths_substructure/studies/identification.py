"""Plant identification from a campaign: its data gathered, the model file and its report.

:func:`gather` runs (or reads) a campaign; :func:`report_identification` writes what
:func:`~rths_substructure.studies.characterisation.characterise` found as a model file and a
report with its figures (``rths identify`` and the main job).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rths_compensator.identification.model_files import write_model
from rths_msgs_py.models.plants import discretise
from rths_msgs_py.sampling import DEFAULT_SAMPLING, Sampling
from rths_substructure.experiment.config import Experiment
from rths_substructure.lab_data import Channels
from rths_substructure.studies.characterisation import (
    Campaign,
    CampaignData,
    CampaignError,
    Characterisation,
    campaign_of,
    characterise,
    records_from_bags,
    records_from_lab_files,
    run_in_process,
    run_through_graph,
    with_campaign,
)
from rths_substructure.studies.progress import progress_bar


@dataclass(frozen=True, kw_only=True)
class LabSources:
    """Recorded tests beyond the first source, where their series are, how to identify.

    Attributes:
        more: The other files, bags or folders (the first is ``gather``'s ``source``).
        channels: Columns, variables or topics of a lab's files (``None``: rths bags).
        sampling: The convention the lab recorded in.
        campaign: Identification settings (``estimator``, ``max_na``, ``max_nb``, ``criterion``).

    """

    more: tuple[Path, ...] = ()
    channels: Channels | None = None
    sampling: Sampling = DEFAULT_SAMPLING
    campaign: Mapping[str, Any] = field(default_factory=dict)


def gather(
    source: Path,
    *,
    graph: bool = False,
    work: Path | None = None,
    domain_id: int | None = None,
    lab: LabSources | None = None,
) -> tuple[CampaignData, Campaign, Experiment | None]:
    """Run (or read) a campaign, with a progress bar over its tests.

    Args:
        source: A campaign file (an experiment file), or a folder of recorded tests
            (``estimation/*/run/bag``, ``validation/*/run/bag``).
        graph: Run each test through the node graph (one bag each) instead of in process.
        work: Folder for the tests run through the graph (needed with ``graph``).
        domain_id: ``ROS_DOMAIN_ID`` of the graph's nodes.
        lab: A lab's own recordings (``source`` is the first of them; CSV, ``.mat``, bags of
            other tools), with where their series are and the campaign settings to identify by.

    Returns:
        The data, the campaign, and the experiment (``None`` for recorded tests).

    Raises:
        CampaignError: ``graph`` without a ``work`` folder, or campaign settings given for a
            campaign file (they are in the file).
        LabDataError: A lab's file that cannot be read as stated.
    """
    from rths_substructure.experiment.config import load_experiment

    recorded = (lab is not None and lab.channels is not None) or source.is_dir()
    changes = dict(lab.campaign) if lab is not None else {}
    if not recorded and changes:
        msg = f'{source}: a campaign file sets the identification in its rths section'
        raise CampaignError(msg)
    campaign = with_campaign(Campaign(), **changes) if changes else Campaign()
    if lab is not None and lab.channels is not None:
        sources = [source, *lab.more]
        data = records_from_lab_files(sources, channels=lab.channels, sampling=lab.sampling)
        return data, campaign, None
    if lab is not None and lab.more:
        msg = 'several sources: only for lab recordings (give --desired and --measured)'
        raise CampaignError(msg)
    if source.is_dir():
        return records_from_bags(source), campaign, None
    experiment = load_experiment(source)
    campaign = campaign_of(experiment)
    if graph and work is None:
        msg = 'work: a folder is needed to run the tests through the graph'
        raise CampaignError(msg)
    bar = progress_bar(len(list(campaign.signals())))
    try:
        if graph:
            assert work is not None
            data = run_through_graph(
                experiment,
                campaign,
                work,
                domain_id=domain_id,
                progress=lambda _: bar.update(),
            )
        else:
            data = run_in_process(experiment, campaign, progress=lambda _: bar.update())
    finally:
        bar.close()
    return data, campaign, experiment


def load_report_libraries() -> None:
    """Import what the report's figures need (matplotlib), ahead of the report."""
    from rths_substructure.analysis import plots  # noqa: F401


def _identification_figures(result: Characterisation, report_dir: Path, *, true_plant: Any) -> None:
    """The report's figures: the BIC winners' histogram and the frequency responses."""
    from rths_substructure.analysis.plots import bode_comparison, order_histogram

    ident = result.identification
    model = ident.model
    f = result.measured.freqs_hz
    measured = result.measured.response
    model_h = model.frequency_response(f)
    order_histogram(
        report_dir / 'histogram.png',
        ident.histogram,
        title=f'BIC winners over {len(ident.winners)} validation sets',
    )
    curves = {f'ARX na={model.na} nb={model.nb}': model_h}
    for k, v in result.fits.items():
        curves[f'{k}-pole fit'] = (
            discretise(v.plant, rate_hz=model.rate_hz).as_sampled(result.sampling)
        ).frequency_response(f)
    if true_plant is not None:
        curves['true plant (simulator)'] = true_plant.frequency_response(f)
    bode_comparison(
        report_dir / 'frequency_response.png',
        f,
        curves,
        measured=measured,
        title='plant: desired to measured displacement',
    )


def _summary_lines(
    result: Characterisation,
    fit: dict[str, float],
    histogram: list[dict[str, int]],
    *,
    true_plant: Any,
) -> list[str]:
    """What the identification found, as the lines printed and put in the report."""
    ident = result.identification
    model = ident.model
    b_plus, b_minus = model.split_zeros()
    excited = float(max(result.campaign.bandwidths_hz))
    f = result.measured.freqs_hz
    band = (f > 0) & (f <= 30)
    model_h = model.frequency_response(f)
    lines = [
        f'identified ARX model: na = {model.na}, nb = {model.nb} '
        f'(won {ident.histogram[ident.best]} of {len(ident.winners)} validation sets), '
        f'data recorded in the {result.sampling} sampling convention',
        'unstable zeros: '
        + (', '.join(f'{z:.4g}' for z in model.zeros[np.abs(model.zeros) >= 1]) or 'none'),
        f'B+* degree {b_plus.size - 1}, B-* degree {b_minus.size - 1}',
        f'zeros against the data (excited to {excited:g} Hz): '
        + (
            ', '.join(
                f'{r["part"]} |z| {r["magnitude"]:.3g} at {r["frequency_hz"]:.1f} Hz '
                + ('(in band)' if r['in_excited_band'] else '(beyond the band)')
                for r in model.zero_table(excited_band_hz=excited)
            )
            or 'none'
        ),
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
        if v.note:
            lines.append(f'{k}-pole fit: {v.note}')
    lines.append(
        'histogram (na, nb: count): '
        + ', '.join(f'({h["na"]},{h["nb"]}): {h["count"]}' for h in histogram[:8])
    )
    return lines


def report_identification(
    result: Characterisation, out: Path, report_dir: Path, *, true_plant: Any, seconds: float
) -> list[str]:
    """Write the model file and the report; return the summary lines printed."""
    ident = result.identification
    model = ident.model
    excited = float(max(result.campaign.bandwidths_hz))  # the data's upper band edge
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
        sampling=result.sampling,
        excited_band_hz=[0.0, excited],
        zero_support=model.zero_table(excited_band_hz=excited),
        seconds=seconds,
    )
    report_dir.mkdir(parents=True, exist_ok=True)
    _identification_figures(result, report_dir, true_plant=true_plant)
    lines = _summary_lines(result, fit, histogram, true_plant=true_plant)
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


def identify_campaign(
    source: Path,
    out: Path,
    *,
    report_dir: Path | None = None,
    graph: bool = False,
    work: Path | None = None,
    domain_id: int | None = None,
    lab: LabSources | None = None,
) -> list[str]:
    """``rths identify``: gather the campaign, characterise, write the model and its report.

    Returns:
        The summary lines (the report is in ``report_dir``, by default next to the model).

    Raises:
        ExperimentError, CampaignError, BagReadError, AnalysisError, IdentificationError:
            Named.

    """
    import time

    data, campaign, experiment = gather(
        source, graph=graph, work=work or out.with_suffix(''), domain_id=domain_id, lab=lab
    )
    start = time.perf_counter()
    result = characterise(data, campaign, meanwhile=load_report_libraries)
    seconds = time.perf_counter() - start
    report = report_dir or out.parent / f'{out.stem}_report'
    true_plant = experiment.actuator.measured_plant if experiment is not None else None
    lines = report_identification(result, out, report, true_plant=true_plant, seconds=seconds)
    simulated = [data.simulation] if data.simulation else []
    return [*simulated, *lines, f'model: {out}  report: {report / "report.md"}']
