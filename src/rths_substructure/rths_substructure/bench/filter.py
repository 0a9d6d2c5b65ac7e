"""``rths bench filter``: the compensator's step beside ``lfilter`` per sample."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def bench_filter(*, steps: int = 20000) -> dict[int, tuple[float, float, float]]:
    """Per-step cost of the compensator against ``lfilter`` per sample.

    The filter has the FIR compensator's shape: ``n`` taps times an 18th-degree ``A*`` over a
    4th-degree ``B+*`` (the identified Model #2). Timed: the streaming filter alone, the step
    the node runs (``SwitchingCompensator.step``: the filter, the switch check, the blend and
    the warm-start history), and ``lfilter`` called once per sample with its state carried
    (``zi``), which is what a node would do without a streaming filter. Returns
    ``{n: (filter, node step, lfilter)}`` in us per step.
    """
    from scipy.signal import lfilter

    from rths_compensator.design.compensator_design import CompensatorDesign
    from rths_compensator.runtime.filters import StreamingFilter
    from rths_compensator.runtime.switching import SwitchingCompensator

    rng = np.random.default_rng(0)
    poles = np.r_[
        0.9 * np.exp(1j * np.array([0.2, -0.2])), 0.8 * np.exp(1j * np.array([0.5, -0.5]))
    ]
    den = np.real(np.poly(poles))
    x = rng.standard_normal(steps) * 1e-3
    results = {}

    def per_step(step: Callable[[float], object]) -> float:
        start = time.perf_counter()
        for v in x:
            step(float(v))
        return (time.perf_counter() - start) / steps * 1e6

    print(f'compensator step cost, {steps} steps (us per step):')
    print(
        f'  {"n":>5}{"taps":>7}{"StreamingFilter":>17}{"node step":>11}'
        f'{"lfilter per sample":>20}{"lfilter / node":>16}'
    )
    for n in (25, 50, 100, 200, 300, 400):
        num = rng.standard_normal(n + 18)
        ours = per_step(StreamingFilter(num, den).step)
        design = CompensatorDesign(type='fir', rate_hz=1024.0, num=num, den=den)
        node = per_step(SwitchingCompensator(design, history_steps=4096, blend_steps=102).step)
        zi = np.zeros(max(num.size, den.size) - 1)
        sample = np.zeros(1)
        start = time.perf_counter()
        for v in x:
            sample[0] = v
            _, zi = lfilter(num, den, sample, zi=zi)
        theirs = (time.perf_counter() - start) / steps * 1e6
        results[n] = (ours, node, theirs)
        print(
            f'  {n:>5}{num.size:>7}{ours:>17.2f}{node:>11.2f}{theirs:>20.2f}{theirs / node:>16.2f}'
        )
    return results
