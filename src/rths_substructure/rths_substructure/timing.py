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


LATENCY_BIN_S = 1e-6
"""The resolution of the loop's own latency percentiles (1 us)."""
LATENCY_BINS = 100_000
"""Bins of :data:`LATENCY_BIN_S` from 0 (to 100 ms); a longer latency is counted in the last
one (its value is then the maximum, which is kept exactly)."""


class LoopTiming:
    """Timing of a run, step by step, in memory that does not grow with the run.

    Only the steps in flight keep their send time (a step never answered stays: the watchdog
    ends such a run); each latency goes into a histogram of
    :data:`LATENCY_BINS` bins of :data:`LATENCY_BIN_S` (0.8 MB), from which the percentiles are
    read to 1 us. Deadline misses, the steps timed and the maximum are exact.

    Args:
        rate_hz: Loop rate (the deadline of a step is one period after it was due).

    """

    def __init__(self, *, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self.start: float | None = None
        self.misses = 0
        self.consecutive_misses = 0
        self.steps_timed = 0
        self._in_flight: dict[int, float] = {}
        self._counts = np.zeros(LATENCY_BINS, dtype=np.int64)
        self._max_s = 0.0

    def due(self, step: int) -> float:
        """When ``step`` is due (the clock of :meth:`sent_at`), once the run has started."""
        assert self.start is not None
        return self.start + step * self.period_s

    def sent_at(self, step: int, now: float) -> None:
        """Step ``step`` went out at ``now`` (the first one starts the clock)."""
        if self.start is None:
            self.start = now
        self._in_flight[step] = now

    def received_at(self, step: int, now: float) -> bool:
        """Step ``step``'s measurement arrived at ``now``; whether it missed its deadline."""
        sent = self._in_flight.pop(step, None)
        if sent is not None:  # timed once (a duplicate, or a step never sent, is not)
            latency = now - sent
            self._counts[min(max(int(latency / LATENCY_BIN_S), 0), LATENCY_BINS - 1)] += 1
            self._max_s = max(self._max_s, latency)
            self.steps_timed += 1
        late = now > self.due(step + 1)
        if late:
            self.misses += 1
            self.consecutive_misses += 1
        else:
            self.consecutive_misses = 0
        return late

    @staticmethod
    def _percentile_s(counts: np.ndarray, cumulative: np.ndarray, q: float, max_s: float) -> float:
        """The ``q``-th percentile (numpy's linear rule, each bin's values spread evenly)."""
        timed = int(cumulative[-1])
        rank = q / 100.0 * (timed - 1)

        def at(j: int) -> float:  # the j-th smallest latency (0-based)
            i = int(np.searchsorted(cumulative, j, side='right'))
            if i == LATENCY_BINS - 1:  # beyond the histogram: the largest is exact
                return max_s if j == timed - 1 else max(LATENCY_BINS * LATENCY_BIN_S, max_s)
            before = int(cumulative[i - 1]) if i else 0
            return min((i + (j - before + 0.5) / counts[i]) * LATENCY_BIN_S, max_s)

        low = int(np.floor(rank))
        high = min(low + 1, timed - 1)
        return at(low) + (rank - low) * (at(high) - at(low))

    def summary(self) -> dict[str, Any]:
        """Latency percentiles, the maximum and the deadline misses so far.

        Called from another thread than the loop's: it reads one copy of the histogram, so
        its figures agree with each other while the loop goes on.
        """
        # Only the bins up to the largest latency so far: a copy of the whole histogram (and
        # its cumulative sum) would hold the interpreter long enough to delay the loop.
        top = min(int(self._max_s / LATENCY_BIN_S) + 1, LATENCY_BINS)
        counts = self._counts[:top].copy()
        max_s = self._max_s  # after the copy: at least every latency in it
        cumulative = np.cumsum(counts)
        timed = int(cumulative[-1])
        if not timed:
            out = LatencySummary().as_json()
        else:
            out = LatencySummary(
                deadline_misses=self.misses,
                latency_max_ms=max_s * 1e3,
                **{
                    key: self._percentile_s(counts, cumulative, q, max_s) * 1e3
                    for key, q in PERCENTILES.items()
                },
            ).as_json()
        out['deadline_misses'] = self.misses
        out['steps_timed'] = timed
        return out
