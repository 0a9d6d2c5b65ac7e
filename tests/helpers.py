"""Helpers the tests share: the repository's paths, an isolated ROS 2 environment, runners.

Fixtures and pytest hooks live in ``conftest.py``; everything else a test imports is here
(``from helpers import ...``; ``tests`` is on pytest's ``pythonpath``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
RTHS = Path(sys.executable).parent / 'rths'


_next_domain = iter(range(101, 0, -1))
_next_tag = iter(range(1_000_000))


def cpu_latency_requests_possible() -> bool:
    """Whether this process may hold a CPU latency request (tried with one that changes nothing)."""
    from rths_msgs_py.runtime.realtime import CPU_LATENCY_MAX_US, CpuLatencyRequest

    probe = CpuLatencyRequest(CPU_LATENCY_MAX_US)
    held = probe.held
    probe.release()
    return held


def isolated_env() -> dict[str, str]:
    """Environment with a ROS_DOMAIN_ID of its own and localhost-only discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(next(_next_domain) - os.getpid() % 10)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    # every process started with this environment carries the tag, its children too (a
    # compensator's design worker): how assert_no_process_left finds what was orphaned
    env['RTHS_TEST_TAG'] = f'{os.getpid()}-{env["ROS_DOMAIN_ID"]}-{next(_next_tag)}'
    return env


def tagged_processes(env: dict[str, str]) -> list[int]:
    """The live processes started with ``env`` (from :func:`isolated_env`) or by them."""
    tag = f'RTHS_TEST_TAG={env["RTHS_TEST_TAG"]}'.encode()
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            if tag in (entry / 'environ').read_bytes().split(b'\0') and _alive(int(entry.name)):
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f'/proc/{pid}/stat').read_text().split()[2] != 'Z'


def assert_no_process_left(out: Path, env: dict[str, str] | None = None) -> None:
    """Every process ``rths run`` started (``processes.json``) has ended.

    With the run's ``env``, so has every process they started (a design worker, its resource
    tracker), whoever their parent is now.
    """
    import json
    import time

    pids = json.loads((out / 'processes.json').read_text())
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(p) for p in pids.values()):
        time.sleep(0.1)
    assert not [n for n, p in pids.items() if _alive(p)]
    if env is not None:
        while time.monotonic() < deadline and tagged_processes(env):
            time.sleep(0.1)
        left = {p: Path(f'/proc/{p}/cmdline').read_bytes()[:120] for p in tagged_processes(env)}
        assert not left, left


def run_rths(
    *args: str | Path, env: dict[str, str] | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run the installed ``rths`` tool and capture its output."""
    return subprocess.run(
        [str(RTHS), *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def write_experiment(path: Path, *, duration_s: float = 6.0, **sections: dict) -> Path:
    """An experiment file based on the standard tracking test, with overrides per node."""
    import yaml

    doc = yaml.safe_load((CONFIG / 'tracking_blwn.yaml').read_text())
    doc['substructure']['ros__parameters']['signal']['duration_s'] = duration_s
    for node, params in sections.items():
        target = doc.setdefault(node, {'ros__parameters': {}})['ros__parameters']
        for key, value in params.items():
            *parents, leaf = key.split('.')
            for part in parents:
                target = target.setdefault(part, {})
            target[leaf] = value
            target = doc[node]['ros__parameters']
    path.write_text(yaml.safe_dump(doc))
    return path


@contextlib.contextmanager
def standalone_compensator(env: dict[str, str], *ros_args: str) -> Iterator[list[str | int]]:
    """A compensator node on its own (``python -m rths_compensator.node``) for the block.

    ``ros_args`` follow ``--ros-args`` (``-p name:=value`` ...). It is stopped with SIGINT when
    the block ends; the yielded list then holds its output and its exit code.
    """
    extra = ['--ros-args', *ros_args] if ros_args else []
    node = subprocess.Popen(
        [sys.executable, '-m', 'rths_compensator.node', *extra],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    output: list[str | int] = []
    try:
        yield output
    finally:
        node.send_signal(signal.SIGINT)
        output += [node.communicate(timeout=20)[0], node.returncode]


def run_with_fake_node(
    fake_script: str, fake_arg: str, config: Path, bag: Path, *, real: tuple[str, ...]
) -> str:
    """Run the ``real`` nodes (the recorder and the substructure among them) against a fake
    node (a Python script taking one argument) until the substructure exits with 3 (aborted)
    and the recorder has closed the bag; stop everything; return the substructure's output."""
    from rths_substructure.graph.launch import node_argv

    env = isolated_env()
    procs = {
        'fake': subprocess.Popen(
            [sys.executable, '-c', fake_script, fake_arg],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    }
    for name in real:
        overrides = {'output': str(bag)} if name == 'recorder' else {'expected_recorders': 1}
        procs[name] = subprocess.Popen(
            node_argv(name, config, overrides),
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
    try:
        out, _ = procs['substructure'].communicate(timeout=120)
        assert procs['substructure'].returncode == 3, out
        procs['recorder'].wait(timeout=30)
        return out
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            try:
                p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()


def write_vrths_model(path: Path) -> Path:
    """A model file of the vRTHS transfer system at 4096 Hz as ``rths identify`` writes one.

    The ARX model is the plant's exact ZOH discretisation (no identification run); its
    "3-pole continuous fit" is the closed form's three slowest poles at the plant's DC gain
    (a fit proper takes minutes at 4096 Hz), so that the model-based compensators can be
    designed on the benchmark quickly.
    """
    import numpy as np

    from rths_actuator_sim.models.transfer_system import TransferSystem
    from rths_compensator.identification.arx_fit import write_model
    from rths_msgs_py.models.arx import ArxModel

    system = TransferSystem()
    plant = system.discretise(rate_hz=4096.0)
    num, den = plant.transfer_function()
    model = ArxModel(a=den / den[0], b=np.trim_zeros(num, 'b') / den[0], rate_hz=4096.0)
    poles = np.roots(system.closed_form().den)
    slow = poles[np.argsort(np.abs(poles))][:3]
    gain = float(np.real(np.prod(-slow))) * model.dc_gain
    fit = {'poles': [[float(p.real), float(p.imag)] for p in slow], 'K': gain}
    write_model(path, model, continuous_fits={'3_poles': fit})
    return path


def param_client(script: str, env: dict[str, str], *argv: str) -> dict:
    """Run a parameter-client script (it prints one JSON line last) and return that line."""
    proc = subprocess.run(
        [sys.executable, '-c', script, *argv],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])
