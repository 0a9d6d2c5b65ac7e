"""Loop timing: per-step latency, deadlines and their summary (pure; no rclpy).

A step's latency is the time from publishing its desired displacement to receiving its
measurement. Its deadline is the next step's wall-clock time: with real-time pacing a
measurement that arrives after step ``k + 1`` was due makes step ``k`` late. Late steps are
counted, never dropped: the next step then goes out as soon as the late measurement is in.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

PERCENTILES = {'latency_p50_ms': 50.0, 'latency_p99_ms': 99.0, 'latency_p999_ms': 99.9}


@dataclass(frozen=True, kw_only=True)
class LatencySummary:
    """Deadline misses and latency percentiles of a run or segment (``None``: nothing timed).

    Attributes:
        deadline_misses: Steps whose latency exceeded one period (``None`` when no step was
            timed, or the loop is not paced by the clock).
        latency_p50_ms: Median latency.
        latency_p99_ms: 99th percentile.
        latency_p999_ms: 99.9th percentile.
        latency_max_ms: Largest latency.

    """

    KEYS: ClassVar[tuple[str, ...]] = (
        'deadline_misses',
        *PERCENTILES,
        'latency_max_ms',
    )

    deadline_misses: int | None = None
    latency_p50_ms: float | None = None
    latency_p99_ms: float | None = None
    latency_p999_ms: float | None = None
    latency_max_ms: float | None = None

    @classmethod
    def from_json(cls, payload: Mapping[str, Any]) -> LatencySummary:
        """Read the summary's keys from a JSON object (others are ignored)."""
        return cls(**{key: payload.get(key) for key in cls.KEYS})

    def as_json(self) -> dict[str, Any]:
        """``deadline_misses`` then the percentiles and the maximum, in ms."""
        return asdict(self)


def latency_summary(latency_s: npt.ArrayLike, *, period_s: float) -> LatencySummary:
    """Deadline misses (latency over one period) and the latency percentiles in ms."""
    lat = np.asarray(latency_s, dtype=float)
    lat = lat[np.isfinite(lat)]
    if lat.size == 0:
        return LatencySummary()
    p50, p99, p999 = (float(np.percentile(lat, q) * 1e3) for q in PERCENTILES.values())
    return LatencySummary(
        deadline_misses=int(np.count_nonzero(lat > period_s)),
        latency_p50_ms=p50,
        latency_p99_ms=p99,
        latency_p999_ms=p999,
        latency_max_ms=float(lat.max() * 1e3),
    )


class LoopTiming:
    """Timing of a run, step by step.

    Args:
        steps: Steps of the run.
        rate_hz: Loop rate (the deadline of a step is one period after it was due).

    """

    def __init__(self, *, steps: int, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self.sent = np.full(steps, np.nan)
        self.received = np.full(steps, np.nan)
        self.start: float | None = None
        self.misses = 0
        self.consecutive_misses = 0

    def due(self, step: int) -> float:
        """When ``step`` is due (the clock of :meth:`sent_at`), once the run has started."""
        assert self.start is not None
        return self.start + step * self.period_s

    def sent_at(self, step: int, now: float) -> None:
        """Step ``step`` went out at ``now`` (the first one starts the clock)."""
        if self.start is None:
            self.start = now
        self.sent[step] = now

    def received_at(self, step: int, now: float) -> bool:
        """Step ``step``'s measurement arrived at ``now``; whether it missed its deadline."""
        self.received[step] = now
        late = now > self.due(step + 1)
        if late:
            self.misses += 1
            self.consecutive_misses += 1
        else:
            self.consecutive_misses = 0
        return late

    def summary(self) -> dict[str, Any]:
        """Latency percentiles, the maximum and the deadline misses so far."""
        out = latency_summary(self.received - self.sent, period_s=self.period_s).as_json()
        out['deadline_misses'] = self.misses
        out['steps_timed'] = int(np.count_nonzero(np.isfinite(self.received)))
        return out
