"""The paper's Table 4 in simulation (``rths table4``): tracking without compensation."""

from __future__ import annotations

from typing import Any

from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.compensator import Compensator
from rths_msgs_py.models.plants import MODEL_1, MODEL_2, discretise
from rths_substructure.analysis.paper import TABLE4_UNCOMPENSATED
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise


def table4_rows(*, duration_s: float = 20.0, seed: int = 1) -> list[dict[str, Any]]:
    """Table 4 in simulation: no compensation, BLWN 0.2 in, Models #1 and #2, in process.

    Measured in the paper's sampling convention (``tick``, the simulator's default).
    """
    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_msgs_py.models.specimen import Specimen
    from rths_substructure.analysis.run import tracking_metrics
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
                compensator=Compensator(build_design(CompensatorSpec.of('none'), rate_hz=rate)),
                actuator=ActuatorSimulator(
                    plant=discretise(plant, rate_hz=rate), specimen=Specimen()
                ),
                rate_hz=rate,
            )
            metrics = tracking_metrics(
                record.desired, record.displacement, rate_hz=rate, band_hz=(0.0, bw)
            )
            rows.append(
                {
                    'model': plant.name,
                    'bandwidth_hz': bw,
                    'delay_ms': metrics.delay_ms,
                    'fitted_delay_ms': metrics.fitted_delay_ms,
                    'rmse_percent': metrics.rmse_percent,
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
