"""Plant characterisation (the paper's Section 4): BLWN tests, ARX identification, fits.

A campaign is the paper's identification set, 10 BLWN desired displacements (bandwidths 0-64
and 0-128 Hz, peaks 0.1, 0.2, 0.5, 1 and 1.5 in), and a separate validation set (72 signals by
default, the same grid with their own seeds). Each test runs the actuator simulator of an
experiment file, either in this process (:func:`run_in_process`) or through the node graph,
one recorded bag per test (:func:`run_through_graph`); both give the same data, since they run
the same cores. In process, a test whose plant allows it is simulated whole rather than step by
step (:func:`~rths_substructure.experiment.in_process.run_tracking`), as
:attr:`CampaignData.simulation` states. :func:`characterise` then identifies the ARX model by
BIC and fits the continuous 3- and 4-pole models of Table 3 to the measured frequency response.
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from rths_actuator_sim.parameters import build_simulator
from rths_compensator.identification.arx_fit import (
    CRITERIA,
    ESTIMATORS,
    MAX_ORDER,
    Identification,
    IdentificationResult,
    IoRecord,
)
from rths_compensator.identification.continuous_fit import ContinuousFit, fit_all_pole
from rths_compensator.metrics import FrequencyResponseEstimate, estimate_frequency_response_many
from rths_compensator.runtime.compensator import Compensator
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import load_yaml
from rths_msgs_py.sampling import DEFAULT_SAMPLING, Sampling, check_sampling, recorded_sampling
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
from rths_substructure.experiment.config import Experiment, ExperimentError

if TYPE_CHECKING:
    from rths_substructure.lab_data import Channels

INCH = 0.0254
PAPER_PEAKS_M = tuple(p * INCH for p in (0.1, 0.2, 0.5, 1.0, 1.5))
PAPER_BANDWIDTHS_HZ = (64.0, 128.0)


class CampaignError(RthsError, ValueError):
    """A campaign definition that cannot run; the message names the field."""


@dataclass(frozen=True, kw_only=True)
class Campaign:
    """What a characterisation runs.

    Attributes:
        bandwidths_hz: BLWN bandwidths of the identification set.
        peaks_m: BLWN peaks of the identification set.
        duration_s: Length of each test.
        validation_sets: Number of validation tests (the grid again, new seeds).
        seed: First seed; identification tests use ``seed + i``, validation ``seed + 1000 + i``.
        max_na: Largest ``na`` tried.
        max_nb: Largest ``nb`` tried.
        criterion: Error used in BIC: ``simulation`` or ``prediction``.
        estimator: ``arx`` (the paper's least squares) or ``steiglitz_mcbride`` (refined to the
            output-error fit; for sensor noise far above the excited band).
        fit_band_hz: Band of the continuous fits.

    """

    bandwidths_hz: tuple[float, ...] = PAPER_BANDWIDTHS_HZ
    peaks_m: tuple[float, ...] = PAPER_PEAKS_M
    duration_s: float = 20.0
    validation_sets: int = 72
    seed: int = 100
    max_na: int = MAX_ORDER
    max_nb: int = MAX_ORDER
    criterion: str = 'simulation'
    estimator: str = 'arx'
    fit_band_hz: tuple[float, float] = (0.0, 100.0)

    @classmethod
    def from_mapping(cls, doc: Mapping[str, Any]) -> Campaign:
        """From the ``rths: ros__parameters: identification:`` section of a file."""
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(doc) - known)
        if unknown:
            msg = f'identification.{unknown[0]}: unknown field (known: {", ".join(sorted(known))})'
            raise CampaignError(msg)
        values: dict[str, Any] = {}
        for name, value in doc.items():
            default = getattr(cls, name)
            try:
                if isinstance(default, tuple):
                    values[name] = tuple(float(v) for v in value)
                else:
                    values[name] = type(default)(value)
            except (TypeError, ValueError):
                msg = f'identification.{name}: expected {type(default).__name__}, got {value!r}'
                raise CampaignError(msg) from None
        campaign = cls(**values)
        campaign.check()
        return campaign

    def check(self) -> None:
        """Refuse impossible settings, naming the field."""
        if not self.bandwidths_hz or not self.peaks_m:
            msg = 'identification.bandwidths_hz/peaks_m: need at least one of each'
            raise CampaignError(msg)
        if any(p <= 0 for p in self.peaks_m):
            msg = 'identification.peaks_m: peaks must be positive'
            raise CampaignError(msg)
        if self.validation_sets < 1:
            msg = 'identification.validation_sets: need at least one'
            raise CampaignError(msg)
        if not (1 <= self.max_na <= MAX_ORDER and 1 <= self.max_nb <= MAX_ORDER):
            msg = f'identification.max_na/max_nb: orders go from 1 to {MAX_ORDER}'
            raise CampaignError(msg)
        if self.criterion not in CRITERIA:
            msg = f'identification.criterion: must be one of {", ".join(CRITERIA)}'
            raise CampaignError(msg)
        if self.estimator not in ESTIMATORS:
            msg = f'identification.estimator: must be one of {", ".join(ESTIMATORS)}'
            raise CampaignError(msg)
        if self.duration_s <= 0:
            msg = 'identification.duration_s: must be positive'
            raise CampaignError(msg)

    def signals(self) -> Iterator[tuple[str, str, BandLimitedWhiteNoise]]:
        """``(set, label, signal)`` of every test: the identification set, then validation."""
        grid = list(itertools.product(self.bandwidths_hz, self.peaks_m))
        for i, (bw, peak) in enumerate(grid):
            yield (
                'estimation',
                f'e{i:02d}_bw{bw:g}_pk{peak * 1e3:g}mm',
                BandLimitedWhiteNoise(
                    bandwidth_hz=bw, peak_m=peak, duration_s=self.duration_s, seed=self.seed + i
                ),
            )
        for i in range(self.validation_sets):
            bw, peak = grid[i % len(grid)]
            yield (
                'validation',
                f'v{i:02d}_bw{bw:g}_pk{peak * 1e3:g}mm',
                BandLimitedWhiteNoise(
                    bandwidth_hz=bw,
                    peak_m=peak,
                    duration_s=self.duration_s,
                    seed=self.seed + 1000 + i,
                ),
            )


@dataclass(frozen=True, kw_only=True)
class CampaignData:
    """The tests' records, by set, and the sampling convention they were recorded in.

    ``simulation`` is the log's line on how tests run in process were simulated (how many
    whole, how many stepped and why); empty for recorded tests.
    """

    estimation: list[IoRecord] = field(repr=False)
    validation: list[IoRecord] = field(repr=False)
    sampling: Sampling = DEFAULT_SAMPLING
    simulation: str = ''


def campaign_of(experiment: Experiment) -> Campaign:
    """The campaign described in the experiment file's ``rths`` section."""
    section = experiment.tool.get('identification')
    if section is None:
        return Campaign()
    if not isinstance(section, Mapping):
        msg = f'{experiment.path}: rths.identification: expected a mapping'
        raise ExperimentError(msg)
    try:
        return Campaign.from_mapping(section)
    except CampaignError as err:
        msg = f'{experiment.path}: rths.{err}'
        raise ExperimentError(msg) from None


def _test_parameters(experiment: Experiment, index: int) -> dict[str, Any]:
    """The actuator's parameters for test ``index``: its own sensor-noise seed."""
    params = dict(experiment.parameters['actuator_sim'])
    params['noise.seed'] = int(params['noise.seed']) + index
    return params


def run_in_process(
    experiment: Experiment,
    campaign: Campaign,
    *,
    progress: Callable[[str], None] | None = None,
    whole_record: bool = True,
) -> CampaignData:
    """Run every test of the campaign in this process with the experiment's actuator.

    Args:
        experiment: The experiment file (actuator and compensator).
        campaign: The tests.
        progress: Called with each test's label once it has run.
        whole_record: Simulate each test whole where its plant allows (``False``: step).

    """
    from rths_substructure.experiment.in_process import run_tracking

    rate = experiment.rate_hz
    sets: dict[str, list[IoRecord]] = {'estimation': [], 'validation': []}
    sampling = experiment.actuator.sampling
    simulations: Counter[str] = Counter()
    for index, (which, label, signal) in enumerate(campaign.signals()):
        actuator = build_simulator(
            _test_parameters(experiment, index), base_dir=experiment.path.parent
        )
        compensator = Compensator(experiment.compensator)
        desired = signal.generate(rate)
        record = run_tracking(
            desired,
            compensator=compensator,
            actuator=actuator,
            rate_hz=rate,
            whole_record=whole_record,
        )
        simulations[record.simulation] += 1
        if record.trip is not None:
            trip = record.trip
            msg = f'test {label}: the actuator tripped at step {trip.step}: {trip.reason}'
            raise CampaignError(msg)
        sets[which].append(
            IoRecord(u=record.desired, y=record.displacement, rate_hz=rate, label=label)
        )
        if progress:
            progress(label)
    return CampaignData(
        estimation=sets['estimation'],
        validation=sets['validation'],
        sampling=sampling,
        simulation='; '.join(f'{n} tests {how}' for how, n in simulations.items()),
    )


def write_test_files(
    experiment: Experiment, campaign: Campaign, out_dir: Path
) -> list[tuple[str, str, Path]]:
    """One experiment file per test (signal and noise seed set), for runs through the graph."""
    base = load_yaml(experiment.path.read_text(encoding='utf-8'))
    base.pop('rths', None)
    files = []
    for index, (which, label, signal) in enumerate(campaign.signals()):
        doc = yaml.safe_load(yaml.safe_dump(base))
        sub = doc.setdefault('substructure', {'ros__parameters': {}})['ros__parameters']
        sub['signal'] = {
            'source': 'blwn',
            'bandwidth_hz': signal.bandwidth_hz,
            'peak_m': signal.peak_m,
            'duration_s': signal.duration_s,
            'seed': signal.seed,
            'taper_s': signal.taper_s,
        }
        act = doc.setdefault('actuator_sim', {'ros__parameters': {}})['ros__parameters']
        act.setdefault('noise', {})
        act['noise']['seed'] = int(_test_parameters(experiment, index)['noise.seed'])
        for key in ('plant_file',):
            if act.get(key) and not Path(act[key]).is_absolute():
                act[key] = str((experiment.path.parent / act[key]).resolve())
        path = out_dir / which / label / 'experiment.yaml'
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
        files.append((which, label, path))
    return files


def records_from_bags(folder: Path) -> CampaignData:
    """Read a campaign run through the graph: ``folder/{estimation,validation}/*/run/bag``."""
    from rths_substructure.recording.recorded_run import loop_arrays, read_run

    sets: dict[str, list[IoRecord]] = {'estimation': [], 'validation': []}
    conventions: set[Sampling] = set()
    for which, records in sets.items():
        for bag in sorted((folder / which).glob('*/run/bag')):
            run = read_run(bag)
            conventions.add(recorded_sampling(run.run_info))
            arrays = loop_arrays(run)
            if not np.all(np.isfinite(arrays['displacement'])):
                msg = f'{bag}: steps are missing; the test did not complete'
                raise CampaignError(msg)
            records.append(
                IoRecord(
                    u=arrays['desired'],
                    y=arrays['displacement'],
                    rate_hz=run.rate_hz,
                    label=bag.parent.parent.name,
                )
            )
    if not sets['estimation'] or not sets['validation']:
        msg = f'{folder}: expected bags in estimation/*/run/bag and validation/*/run/bag'
        raise CampaignError(msg)
    if len(conventions) > 1:
        msg = f'{folder}: the tests were recorded in different sampling conventions'
        raise CampaignError(msg)
    return CampaignData(
        estimation=sets['estimation'],
        validation=sets['validation'],
        sampling=conventions.pop(),
    )


def lab_tests(sources: Sequence[Path]) -> dict[str, list[Path]]:
    """A lab's tests, one file (or bag folder) each, split into estimation and validation.

    A folder with ``estimation/`` and ``validation/`` subfolders gives their entries; otherwise
    every file or bag given (a plain folder: its entries, sorted) is one test, and the tests
    go to estimation and validation in turn (the 1st, 3rd, ... estimate; the 2nd, 4th, ...
    validate).

    Raises:
        LabDataError: No test, or fewer than two.

    """
    from rths_substructure.lab_data import LabDataError, recording_format

    def entries(folder: Path) -> list[Path]:
        return sorted(p for p in folder.iterdir() if not p.name.startswith('.'))

    if len(sources) == 1 and (sources[0] / 'estimation').is_dir():
        folder = sources[0]
        sets = {which: entries(folder / which) for which in ('estimation', 'validation')}
        if not sets['validation']:
            msg = f'{folder}/validation: no test there'
            raise LabDataError(msg)
    else:
        tests: list[Path] = []
        for source in sources:
            is_bag = source.is_dir() and recording_format(source) == 'rosbag2'
            tests += entries(source) if source.is_dir() and not is_bag else [source]
        if len(tests) < 2:
            msg = f'{", ".join(map(str, sources))}: need at least two tests (estimate, validate)'
            raise LabDataError(msg)
        sets = {'estimation': tests[0::2], 'validation': tests[1::2]}
    if not sets['estimation']:
        msg = f'{sources[0]}/estimation: no test there'
        raise LabDataError(msg)
    return sets


def records_from_lab_files(
    sources: Sequence[Path], *, channels: Channels, sampling: Sampling = DEFAULT_SAMPLING
) -> CampaignData:
    """A lab's recordings (CSV, ``.mat``, bags of other tools) as a campaign's data.

    Args:
        sources: Files, bag folders or folders of them (:func:`lab_tests`).
        channels: Where the desired and measured series are in each.
        sampling: The convention they were recorded in (a lab controller's is ``tick``).

    Raises:
        LabDataError: A file that cannot be read as stated (named), or tests at different rates.

    """
    from rths_substructure.lab_data import RATE_TOLERANCE, LabDataError, read_recording

    sets: dict[str, list[IoRecord]] = {'estimation': [], 'validation': []}
    rates = set()
    for which, paths in lab_tests(sources).items():
        for path in paths:
            recording = read_recording(path, channels=channels)
            rates.add(recording.rate_hz)
            sets[which].append(
                IoRecord(
                    u=recording.desired,
                    y=recording.measured,
                    rate_hz=recording.rate_hz,
                    label=path.name if path.is_dir() else path.stem,
                )
            )
    if max(rates) > min(rates) * (1 + RATE_TOLERANCE):
        msg = f'the tests are at different rates ({", ".join(f"{r:g}" for r in sorted(rates))} Hz)'
        raise LabDataError(msg)
    return CampaignData(
        estimation=sets['estimation'],
        validation=sets['validation'],
        sampling=check_sampling(sampling),
    )


def run_through_graph(
    experiment: Experiment,
    campaign: Campaign,
    out_dir: Path,
    *,
    domain_id: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> CampaignData:
    """Run every test through the node graph (one bag each), then read the bags back."""
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import run_experiment

    for _, label, path in write_test_files(experiment, campaign, out_dir):
        result = run_experiment(
            load_experiment(path), path.parent / 'run', domain_id=domain_id, say=lambda _: None
        )
        if not result.ok:
            msg = f'test {label} did not finish: {result.fault or result.substructure_code}'
            raise CampaignError(msg)
        if progress:
            progress(label)
    return records_from_bags(out_dir)


@dataclass(frozen=True, kw_only=True)
class Characterisation:
    """Everything ``rths identify`` reports."""

    campaign: Campaign
    identification: IdentificationResult = field(repr=False)
    measured: FrequencyResponseEstimate = field(repr=False)
    fits: dict[int, ContinuousFit]
    validation_fit_percent: float
    sampling: Sampling = DEFAULT_SAMPLING


def characterise(
    data: CampaignData, campaign: Campaign, *, meanwhile: Callable[[], object] | None = None
) -> Characterisation:
    """Identify the ARX model by BIC and fit the 3- and 4-pole continuous models.

    The continuous fits are made while the ARX models' refinements run in other processes, and
    then ``meanwhile`` is called (other work of the caller's, such as loading the report's
    libraries), before the refinements are waited for.
    """
    with Identification(
        data.estimation,
        data.validation,
        max_na=campaign.max_na,
        max_nb=campaign.max_nb,
        criterion=campaign.criterion,
        estimator=campaign.estimator,
    ) as pending:
        rate = data.estimation[0].rate_hz
        measured = estimate_frequency_response_many(
            [(r.u, r.y) for r in data.estimation], rate_hz=rate
        )
        fits = {
            k: fit_all_pole(
                measured.freqs_hz,
                measured.response,
                poles=k,
                rate_hz=rate,
                band_hz=campaign.fit_band_hz,
                weights=measured.coherence,
                sampling=data.sampling,
            )
            for k in (3, 4)
        }
        if meanwhile is not None:
            meanwhile()
        result = pending.result()
    model = result.model
    fit_pcts = []
    for rec in data.validation:
        sim = model.simulate(rec.u)
        fit_pcts.append(
            100 * (1 - np.linalg.norm(rec.y - sim) / np.linalg.norm(rec.y - rec.y.mean()))
        )
    return Characterisation(
        campaign=campaign,
        identification=result,
        measured=measured,
        fits=fits,
        validation_fit_percent=float(np.mean(fit_pcts)),
        sampling=data.sampling,
    )


def with_campaign(campaign: Campaign, **changes: Any) -> Campaign:
    """A campaign with some fields changed (checked)."""
    out = replace(campaign, **changes)
    out.check()
    return out
