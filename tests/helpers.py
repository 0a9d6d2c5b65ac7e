"""Helpers the tests share: the repository's paths, an isolated ROS 2 environment, runners.

Fixtures and pytest hooks live in ``conftest.py``; everything else a test imports is here
(``from helpers import ...``; ``tests`` is on pytest's ``pythonpath``).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
CHILDREN = ROOT / 'tests' / 'children'
"""The programs the tests start as child processes (scripts ruff checks like the rest)."""
RTHS = Path(sys.executable).parent / 'rths'


def _worker() -> tuple[int, int]:
    """This pytest process's index and the number of processes of the run (pytest-xdist)."""
    name = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
    return int(name[2:] or 0), int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))


_index, _count = _worker()
_next_domain = itertools.cycle(
    range(
        101 - _index - (0 if 'PYTEST_XDIST_WORKER' in os.environ else os.getpid() % 10), 0, -_count
    )
)
"""Domain ids from 101 down: each worker of a parallel run takes every ``count``-th one (a lone
pytest process starts lower by its pid, away from another one's), and starts again from the top
when they run out (a test ends every process it started, so a domain it used is free again)."""
_next_tag = iter(range(1_000_000))
_unread: dict[int, bytes] = {}
"""What :func:`wait_for_line` read past the line it waited for, by process id."""


MACHINE_CPU_LATENCY = 'machine_cpu_latency'
"""The xdist group of the tests that hold or read the machine's CPU latency limit (one limit
for the whole machine): they run one after another on one worker, never beside each other."""


def cpu_latency_requests_possible() -> bool:
    """Whether this process may hold a CPU latency request (tried with one that changes nothing)."""
    from rths_msgs_py.runtime.realtime import CPU_LATENCY_MAX_US, CpuLatencyRequest

    probe = CpuLatencyRequest(CPU_LATENCY_MAX_US)
    held = probe.held
    probe.release()
    return held


def isolated_env() -> dict[str, str]:
    """Environment with a ROS_DOMAIN_ID of its own and localhost-only discovery.

    The domain's shared-memory ports that killed processes left (an earlier run's faults) are
    removed, as the launcher removes them: a node opening one would wait forever.
    """
    from rths_msgs_py.runtime.shared_memory import remove_stale_ports

    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(next(_next_domain))
    remove_stale_ports(int(env['ROS_DOMAIN_ID']))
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


def wait_until_started(out: Path, timeout: float = 60.0) -> None:
    """Until the substructure of the run in ``out`` logs that every peer connected."""
    log = out / 'logs' / 'substructure.log'
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.is_file() and 'starting' in log.read_text():
            return
        time.sleep(0.1)
    raise AssertionError(f'the run in {out} did not start within {timeout:g} s')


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


IN_PROCESS_VERBS = frozenset(
    {
        'analyze',
        'benchmark',
        'design',
        'docs',
        'export',
        'identify',
        'main',
        'marths',
        'param',
        'run',
        'study',
        'vrths',
    }
)
"""Verbs :func:`run_rths` calls through ``main(argv)`` in this process: no process boundary of
their own is under test (``rths run`` still starts its nodes as processes; ``rths param`` inits
and shuts down rclpy's default context around its call). ``--help`` (the installed script)
runs as a process."""
_DEFAULT_WARNING_FILTERS = (
    ('default', DeprecationWarning, '__main__'),
    ('ignore', DeprecationWarning, ''),
    ('ignore', PendingDeprecationWarning, ''),
    ('ignore', ImportWarning, ''),
    ('ignore', ResourceWarning, ''),
)
"""The interpreter's own warning filters, as a fresh ``rths`` process has them."""


def run_rths(
    *args: str | Path,
    env: dict[str, str] | None = None,
    timeout: float = 300,
    subprocess_: bool = False,
    figures: bool = False,
) -> subprocess.CompletedProcess[str]:
    """Run the ``rths`` tool and capture its output, exit code and warnings.

    A verb of :data:`IN_PROCESS_VERBS` runs in this process (``main(argv)``, with ``env`` as
    the environment while it runs) unless ``subprocess_``; the result is what the installed
    tool would give: its stdout, its stderr with any warning or traceback, its exit code.
    ``rths run`` draws its report's figures only with ``figures`` (a test that asserts on
    them): drawing them costs a run seconds the test is not about.
    """
    argv = [str(a) for a in args]
    if argv[:1] == ['run'] and not figures and '--no-figures' not in argv:
        argv.append('--no-figures')
    if subprocess_ or not argv or argv[0] not in IN_PROCESS_VERBS:
        return subprocess.run(
            [str(RTHS), *argv],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    return _rths_in_process(argv, env)


def _rths_in_process(argv: list[str], env: dict[str, str] | None) -> subprocess.CompletedProcess:
    import io
    import traceback
    import warnings

    from rths_substructure.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    environ = dict(os.environ)
    try:
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            warnings.catch_warnings(record=True) as caught,
        ):
            warnings.resetwarnings()
            for action, category, module in reversed(_DEFAULT_WARNING_FILTERS):
                warnings.filterwarnings(action, category=category, module=module)
            try:
                code = main(argv)
            except SystemExit as exit_:  # argparse, or a verb that exits
                code = exit_.code if isinstance(exit_.code, int) else int(exit_.code is not None)
                if isinstance(exit_.code, str):
                    print(exit_.code, file=sys.stderr)
            except Exception:  # as the interpreter would: the traceback, exit code 1
                traceback.print_exc()
                code = 1
        for w in caught:
            err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno))
    finally:
        os.environ.clear()
        os.environ.update(environ)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    return subprocess.CompletedProcess([str(RTHS), *argv], code, out.getvalue(), err.getvalue())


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


def wait_for_line(proc: subprocess.Popen, line: str, *, timeout: float = 30.0) -> None:
    """Until ``proc`` prints ``line`` (a whole line of its stdout, a pipe); fails at ``timeout``.

    Reads the pipe's descriptor with a deadline, so a process that never prints the line fails
    the test in ``timeout`` with what it did print, instead of blocking in ``readline``.
    """
    assert proc.stdout is not None
    fd = proc.stdout.fileno()
    pending = _unread.pop(proc.pid, b'')
    deadline = time.monotonic() + timeout
    wanted = line.encode()
    printed: list[bytes] = []
    while True:
        while b'\n' in pending:
            one, pending = pending.split(b'\n', 1)
            printed.append(one)
            if one.strip() == wanted:
                _unread[proc.pid] = pending
                return
        left = deadline - time.monotonic()
        ready = select.select([fd], [], [], left)[0] if left > 0 else []
        chunk = os.read(fd, 65536) if ready else b''
        if not chunk:
            ended = 'it ended' if proc.poll() is not None else f'{timeout:g} s passed'
            shown = b' | '.join([*printed, pending]).decode(errors='replace')
            raise AssertionError(f'no {line!r} from the process ({ended}); it printed: {shown!r}')
        pending += chunk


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
    fake_script: Path, fake_arg: str, config: Path, bag: Path, *, real: tuple[str, ...]
) -> str:
    """Run the ``real`` nodes (the recorder and the substructure among them) against a fake
    node (a script of ``CHILDREN`` taking one argument) until the substructure exits with 3
    (aborted) and the recorder has closed the bag; stop everything; return the substructure's
    output."""
    from rths_substructure.graph.launch import node_argv

    env = isolated_env()
    procs = {
        'fake': subprocess.Popen(
            [sys.executable, str(fake_script), fake_arg],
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
    from rths_compensator.identification.model_files import write_model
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


def param_client(script: Path, env: dict[str, str], *argv: str) -> dict:
    """Run a parameter-client script (it prints one JSON line last) and return that line."""
    proc = subprocess.run(
        [sys.executable, str(script), *argv],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])
