"""Where a study's jobs run: the same results in this process, local workers and a Dask cluster."""

from __future__ import annotations

import pytest

from rths_compensator.registry import CompensatorSpec
from rths_substructure.studies.executor import (
    DaskExecutor,
    ExecutorError,
    LocalExecutor,
    make_executor,
)
from rths_substructure.studies.vrths import TrialSpec, design_for, run_trials

from helpers import CONFIG, ROOT


def _square(x: int) -> int:
    return x * x


@pytest.mark.slow
def test_local_executor_keeps_the_order_in_process_and_in_workers():
    jobs = list(range(7))
    seen: list[int] = []
    assert LocalExecutor(workers=1).map(_square, jobs, progress=seen.append) == [
        j * j for j in jobs
    ]
    assert seen == [j * j for j in jobs]
    assert LocalExecutor(workers=2).map(_square, jobs) == [j * j for j in jobs]


def test_executor_refusals_name_the_option():
    with pytest.raises(ExecutorError, match='--executor: must be one of local, dask'):
        make_executor('slurm')
    with pytest.raises(ExecutorError, match='--scheduler: the Dask scheduler address is needed'):
        make_executor('dask')


@pytest.mark.slow
def test_a_dask_cluster_of_two_workers_gives_the_same_benchmark_table():
    from distributed import Client, LocalCluster

    designs = {'sample': design_for('sample', CompensatorSpec.of('sample'))}
    specs = [TrialSpec(case=1, trial=t, seed=3, duration_s=5.0) for t in (1, 2)]
    local = run_trials(specs, designs=designs, config_dir=CONFIG, data_dir=ROOT / 'data')
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    try:
        with Client(cluster) as client:
            remote = run_trials(
                specs,
                designs=designs,
                config_dir=CONFIG,
                data_dir=ROOT / 'data',
                executor=DaskExecutor(scheduler=client),
            )
            workers_used = len(client.scheduler_info()['workers'])
    finally:
        cluster.close()
    assert workers_used == 2
    assert [r.row() for r in remote] == [r.row() for r in local]
    assert local[0].row()['ke'] != local[1].row()['ke']  # two different trials
