"""CPU stalls: how often the machine takes a CPU away from a thread that never waits.

A thread that only reads the clock sees every interruption of its CPU as a gap between two
readings: the kernel's interrupts and, on a virtual machine, the host's scheduling of the
virtual CPU (the idea of ``hwlatdetect``, from user space). ``rths bench loop`` runs one such
thread on each CPU at once, with the loop's real-time settings, beside its no-work floor: the
floor says how late one sleeping thread wakes, this says how much of each CPU a step that
crosses both CPUs can lose on the way.

Each spinner is a process of its own (one interpreter per CPU, no shared lock), started as
``python -m rths_substructure.bench.stalls`` and pinned to its CPU. It spins in windows of
:data:`SPIN_WINDOW_S` with :data:`REST_S` of sleep between them, so that a real-time spinner
stays under the kernel's real-time throttle (by default 0.95 s of each second) and leaves the
machine's other threads their time; the rests are not counted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

from rths_msgs_py.errors import RthsError
from rths_msgs_py.runtime.realtime import ProcessHold, RealtimeSettings, apply_to_thread

MIN_GAP_NS = 50_000
"""The shortest gap between two clock readings counted as a stall (a reading takes well under
a microsecond, so anything this long is the CPU taken away)."""

SPIN_WINDOW_S = 0.9
"""How long a spinner spins before each rest."""

REST_S = 0.1
"""The sleep between two windows: under the real-time throttle, and not counted."""

STALL_THRESHOLDS_MS = (0.1, 0.5, 1.0)
"""The stall lengths ``rths bench loop`` counts, per CPU."""


class StallsError(RthsError, RuntimeError):
    """A spinner could not be started or did not report."""


@dataclass(frozen=True, kw_only=True)
class CpuStalls:
    """What one spinner saw on its CPU.

    Attributes:
        cpu: The CPU it was pinned to.
        observed_s: The time it spun (its rests left out).
        gaps_ns: Every gap between two clock readings over ``min_gap_ns``, in order.
        min_gap_ns: The shortest gap counted.
        refused: One line for each setting asked and not granted (as the loop nodes say).

    """

    cpu: int
    observed_s: float
    gaps_ns: tuple[int, ...]
    min_gap_ns: int = MIN_GAP_NS
    refused: tuple[str, ...] = ()

    def over(self, ms: float) -> int:
        """How many stalls were longer than ``ms`` milliseconds."""
        if ms * 1e6 < self.min_gap_ns:
            msg = f'stalls under {self.min_gap_ns / 1e6:g} ms were not counted, asked {ms:g}'
            raise StallsError(msg)
        return sum(gap > ms * 1e6 for gap in self.gaps_ns)

    @property
    def lost_fraction(self) -> float:
        """The fraction of the observed time the CPU was away in counted stalls."""
        return sum(self.gaps_ns) / 1e9 / self.observed_s if self.observed_s > 0 else 0.0

    @property
    def max_ms(self) -> float:
        """The longest stall, in milliseconds (0 with none)."""
        return max(self.gaps_ns, default=0) / 1e6

    def as_json(self) -> dict[str, object]:
        """For the bench's figures."""
        return {
            'cpu': self.cpu,
            'observed_s': self.observed_s,
            'min_gap_ns': self.min_gap_ns,
            'refused': list(self.refused),
            'max_ms': self.max_ms,
            'lost_fraction': self.lost_fraction,
            **{f'over_{ms:g}_ms': self.over(ms) for ms in STALL_THRESHOLDS_MS},
        }


def spin_for_gaps(
    seconds: float,
    *,
    min_gap_ns: int = MIN_GAP_NS,
    window_s: float = SPIN_WINDOW_S,
    rest_s: float = REST_S,
) -> tuple[float, list[int]]:
    """Read the clock in a tight loop for ``seconds`` of spinning; every gap over ``min_gap_ns``.

    Returns:
        The seconds spun (rests left out) and the gaps, in nanoseconds, in order.

    """
    now = time.perf_counter_ns
    left_ns = int(seconds * 1e9)
    window_ns = int(window_s * 1e9)
    gaps: list[int] = []
    observed_ns = 0
    while left_ns > 0:
        start = previous = now()
        stop = start + min(window_ns, left_ns)
        while previous < stop:
            reading = now()
            gap = reading - previous
            if gap > min_gap_ns:
                gaps.append(gap)
            previous = reading
        observed_ns += previous - start
        left_ns -= previous - start
        if left_ns > 0:
            time.sleep(rest_s)
    return observed_ns / 1e9, gaps


def measure_stalls(
    *,
    seconds: float,
    settings: RealtimeSettings,
    cpus: Sequence[int] | None = None,
    min_gap_ns: int = MIN_GAP_NS,
) -> list[CpuStalls]:
    """One spinner on each of ``cpus`` (default: every CPU this process may use), all at once.

    Each spinner is scheduled as ``settings`` ask (its memory locked, its CPU latency request
    held while it spins), on its own CPU whatever ``settings.cpus`` says.

    Raises:
        StallsError: A spinner failed or did not report within its time and a minute.

    """
    chosen = sorted(os.sched_getaffinity(0)) if cpus is None else list(cpus)
    asked = {**dataclasses.asdict(settings), 'cpus': []}
    spinners = [
        subprocess.Popen(  # noqa: S603 - our own interpreter and module
            [
                sys.executable,
                '-m',
                __name__,
                '--cpu',
                str(cpu),
                '--seconds',
                repr(seconds),
                '--min-gap-ns',
                str(min_gap_ns),
                '--settings',
                json.dumps(asked),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for cpu in chosen
    ]
    results: list[CpuStalls] = []
    try:
        for cpu, spinner in zip(chosen, spinners, strict=True):
            out, err = spinner.communicate(timeout=seconds * (1 + REST_S / SPIN_WINDOW_S) + 60)
            if spinner.returncode != 0 or not out.strip():
                msg = f'the stall spinner on CPU {cpu} ended with {spinner.returncode}: {err}'
                raise StallsError(msg)
            report = json.loads(out.strip().splitlines()[-1])
            results.append(
                CpuStalls(
                    cpu=cpu,
                    observed_s=float(report['observed_s']),
                    gaps_ns=tuple(int(gap) for gap in report['gaps_ns']),
                    min_gap_ns=min_gap_ns,
                    refused=tuple(report['refused']),
                )
            )
    except subprocess.TimeoutExpired as err:
        msg = f'a stall spinner did not report in time: {err}'
        raise StallsError(msg) from err
    finally:
        for spinner in spinners:
            if spinner.poll() is None:
                spinner.kill()
                spinner.wait()
    return results


def print_stalls(stalls: Sequence[CpuStalls], *, scheduling: str) -> None:
    """The per-CPU table ``rths bench loop`` prints before its loop table."""
    if not stalls:
        return
    seconds = min(s.observed_s for s in stalls)
    print(f'CPU stalls, a spinning thread on each CPU at once ({scheduling}, {seconds:.1f} s):')
    over = ''.join(f'{f"over {ms:g} ms":>13}' for ms in STALL_THRESHOLDS_MS)
    print(f'  {"cpu":>4}{over}{"max ms":>9}{"lost %":>9}')
    for s in stalls:
        counts = ''.join(f'{s.over(ms):>13}' for ms in STALL_THRESHOLDS_MS)
        print(f'  {s.cpu:>4}{counts}{s.max_ms:>9.3f}{100 * s.lost_fraction:>9.2f}')
    for why in sorted({why for s in stalls for why in s.refused}):
        print(f'  not in force: {why}')


def main(argv: list[str] | None = None) -> int:
    """One spinner (``measure_stalls`` starts it): its report as one JSON line on stdout.

    It says ``spinning on CPU n`` on stderr once it is scheduled and spins.
    """
    parser = argparse.ArgumentParser(prog='python -m rths_substructure.bench.stalls')
    parser.add_argument('--cpu', type=int, required=True)
    parser.add_argument('--seconds', type=float, required=True)
    parser.add_argument('--min-gap-ns', type=int, default=MIN_GAP_NS)
    parser.add_argument('--settings', default='{}', help='RealtimeSettings fields, as JSON')
    args = parser.parse_args(argv)
    fields = json.loads(args.settings)
    settings = RealtimeSettings(**{**fields, 'cpus': (args.cpu,)})
    hold = ProcessHold.take(settings)
    try:
        refused = [*hold.refused, *apply_to_thread(settings).refused]
        print(f'spinning on CPU {args.cpu}', file=sys.stderr, flush=True)
        observed_s, gaps = spin_for_gaps(args.seconds, min_gap_ns=args.min_gap_ns)
    finally:
        hold.release()
    report = {'observed_s': observed_s, 'gaps_ns': gaps, 'refused': refused}
    print(json.dumps(report), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
