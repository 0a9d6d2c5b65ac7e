"""``rths bench identify``: identification beside one least-squares solve of the largest order."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rths_substructure.experiment.config import load_experiment

if TYPE_CHECKING:
    from rths_compensator.identification.arx_fit import IdentificationResult, IoRecord
    from rths_msgs_py.models.arx import ArxModel


def _one_lstsq(est: list[IoRecord], max_na: int, max_nb: int) -> float:
    """Seconds of one ``numpy.linalg.lstsq`` on all the stacked regressors of the orders."""
    from rths_compensator.identification.arx_fit import regressors

    stacked = np.vstack([regressors(r.u, r.y, max_na=max_na, max_nb=max_nb) for r in est])
    start = time.perf_counter()
    np.linalg.lstsq(stacked[:, :-1], stacked[:, -1], rcond=None)
    return time.perf_counter() - start


def _naive_scores(
    val: list[IoRecord], models: dict[tuple[int, int], ArxModel], total: int
) -> float:
    """``lfilter`` per model on 4 validation sets, scaled to ``total`` models and all sets."""
    from scipy.signal import lfilter

    start = time.perf_counter()
    for rec in val[:4]:
        for m in models.values():
            np.mean((rec.y - lfilter(m.b, m.a, rec.u)) ** 2)
    return (time.perf_counter() - start) * total / len(models) * len(val) / 4


def _bench_case(
    est: list[IoRecord], val: list[IoRecord], title: str, settings: dict[str, Any], prefix: str
) -> tuple[IdentificationResult, dict[str, float]]:
    """One identification timed beside its baselines (printed); the result and the figures."""
    from rths_compensator.identification.arx_fit import (
        identify,
        naive_fit_all,
        naive_steiglitz_mcbride,
    )

    figures: dict[str, float] = {}
    start = time.perf_counter()
    result = identify(est, val, **settings)
    fast = time.perf_counter() - start
    refined = settings.get('estimator') == 'steiglitz_mcbride'
    if refined:  # the refinements run in a process per core: once more in this one alone
        start = time.perf_counter()
        identify(est, val, **settings, workers=1)
        one_process = time.perf_counter() - start
    max_na, max_nb = settings['max_na'], settings['max_nb']
    spread = sorted(result.models)[:: 7 if max_na < 10 else 8]  # across both orders
    start = time.perf_counter()
    naive = naive_fit_all(est, orders=spread, max_na=max_na, max_nb=max_nb)
    if refined:
        naive = {k: naive_steiglitz_mcbride(est, m) for k, m in naive.items()}
    naive_fit = (time.perf_counter() - start) * len(result.models) / len(spread)
    naive_s = naive_fit + _naive_scores(val, naive, len(result.models))
    lstsq = _one_lstsq(est, max_na, max_nb)
    print(f'  {title}:')
    print(f'    {"rths":<36}{fast:8.1f} s = {fast / lstsq:.0f} lstsq')
    if refined:
        print(f'    {"rths in one process":<36}{one_process:8.1f} s')
        figures[f'{prefix}one_process_s'] = one_process
    print(f'    {f"one lstsq of ({max_na}, {max_nb})":<36}{lstsq:8.2f} s')
    print(
        f'    {"naive lstsq + lfilter per model":<36}{naive_s:8.1f} s (fits {naive_fit:.1f} s '
        f'+ scores {naive_s - naive_fit:.1f} s, from {len(spread)} models)'
    )
    print(f'    speed-up: {naive_s / fast:.1f}x; identified (na, nb) = {result.best}')
    return result, figures | {
        f'{prefix}identify_s': fast,
        f'{prefix}lstsq_s': lstsq,
        f'{prefix}naive_s': naive_s,
    }


def bench_identify(
    *, duration_s: float = 20.0, validation_sets: int = 72, model_out: str | None = None
) -> dict[str, float]:
    """Identification of Model #2 from the campaign of ``config/identify_model2.yaml``.

    The campaign's 10 identification and 72 validation tests of 20 s (1 um sensor noise),
    identified twice: as the main job does it (``rths identify``: the file's orders 1..8,
    Steiglitz-McBride, BIC on the simulation error), on all the cores and in one process, and as
    the paper does (841 ARX models, orders 1..29; ``model_out`` gets that model, for
    ``rths bench sweep``). Beside each, measured in the same run: one least-squares solve of
    the largest order (``numpy.linalg.lstsq`` on all the stacked regressors), and the naive
    way: ``numpy.linalg.lstsq`` per model (and per Steiglitz-McBride iteration, each record
    filtered on its own) for the fits and one ``scipy.signal.lfilter`` simulation per model
    and validation set for the scores, timed on a spread of the models (and 4 sets) and scaled
    to all of them.
    """
    import os
    from dataclasses import replace

    from rths_compensator.identification.model_files import write_model
    from rths_substructure.studies.characterisation import campaign_of, run_in_process

    config = Path(__file__).resolve().parents[4] / 'config' / 'identify_model2.yaml'
    experiment = load_experiment(config)
    campaign = replace(
        campaign_of(experiment), duration_s=duration_s, validation_sets=validation_sets
    )
    data = run_in_process(experiment, campaign)
    est, val = data.estimation, data.validation
    print(
        f'identification: {len(est)} identification and {len(val)} validation tests of '
        f'{duration_s:g} s, {len(os.sched_getaffinity(0))} cores:'
    )
    figures: dict[str, float] = {}
    # The main job's identification, then the paper's.
    cases: tuple[tuple[str, dict[str, Any], str], ...] = (
        (
            f'main job: {campaign.max_na * campaign.max_nb} models, orders 1..{campaign.max_na}, '
            f'{campaign.estimator}',
            {
                'max_na': campaign.max_na,
                'max_nb': campaign.max_nb,
                'criterion': campaign.criterion,
                'estimator': campaign.estimator,
            },
            'main_',
        ),
        ('paper: 841 ARX models, orders 1..29', {'max_na': 29, 'max_nb': 29}, ''),
    )
    for title, settings, prefix in cases:
        result, found = _bench_case(est, val, title, settings, prefix)
        figures |= found
    if model_out:
        write_model(Path(model_out), result.model)  # the paper's
    return figures
