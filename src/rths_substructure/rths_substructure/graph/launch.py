"""Starting the node graph as separate processes, waiting for the run, and stopping cleanly.

``rths run`` uses :func:`run_experiment`: the recorder, the actuator simulator, the
compensator and the substructure each run as ``python -m <module> --ros-args --params-file``
in its own process (and its own session, so that a Ctrl-C reaches the launcher, which then
stops them in order); with ``--compose`` the three loop nodes share one process
(:mod:`rths_substructure.nodes.container`) beside the recorder's. Every child gets
``PR_SET_PDEATHSIG``: if the launcher itself dies, its children are terminated, never orphaned.
Each child's output goes to ``DIR/logs/<node>.log``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rths_msgs_py.errors import ExitCode
from rths_msgs_py.files import load_yaml
from rths_msgs_py.runtime.domain import hold_domain, require_free_domain
from rths_msgs_py.runtime.shared_memory import remove_stale_ports
from rths_msgs_py.status import read_status
from rths_substructure.experiment.config import WILDCARD, Experiment, node_parameters
from rths_substructure.graph.processes import ProcessGroup

NODE_MODULES: dict[str, str] = {
    'recorder': 'rths_substructure.nodes.recorder',
    'actuator_sim': 'rths_actuator_sim.node',
    'compensator': 'rths_compensator.node',
    'substructure': 'rths_substructure.nodes.substructure',
}
"""Start order: the recorder first, the loop's master last."""
CONTAINER = 'loop_container'
CONTAINER_MODULE = 'rths_substructure.nodes.container'
"""``--compose``: the three loop nodes in one process (:mod:`rths_substructure.nodes.container`)."""


def ros_environment(domain_id: int | None, *, remote: bool = False) -> dict[str, str]:
    """The children's environment: this one, a domain id, discovery on this machine.

    Discovery reaches the subnet instead when some nodes run on another computer (``remote``);
    a ``ROS_AUTOMATIC_DISCOVERY_RANGE`` already set is kept. A node's numpy runs one BLAS thread
    unless ``OPENBLAS_NUM_THREADS`` says otherwise: a node's arithmetic is small products on
    the loop's thread, and a BLAS thread pool beside it only takes CPU from the loop and its
    peers.
    """
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET' if remote else 'LOCALHOST')
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    env['PYTHONUNBUFFERED'] = '1'
    return env


ABORT_CAUSE_WAIT_S = 0.5
"""After the loop's master aborts: how long a node that is ending on its own may take to be
seen as the cause (a node stopped by SIGTERM closes first, while its peers' watchdogs trip)."""


def _cause_of_abort(group: ProcessGroup, master: str, names: list[str]) -> tuple[str, float | None]:
    """The fault of a loop process that ended by itself just as the master aborted, if any."""
    deadline = time.monotonic() + ABORT_CAUSE_WAIT_S
    while True:
        ended = {
            n: c
            for n, c in group.exited().items()
            if n in names and n != master and c != ExitCode.OK
        }
        if ended:
            name, rc = next(iter(ended.items()))
            return (
                f'{name} exited unexpectedly ({describe_exit(rc)}); test stopped',
                time.monotonic(),
            )
        if time.monotonic() >= deadline:
            return '', None
        time.sleep(0.02)


@dataclass(frozen=True, kw_only=True)
class RunResult:
    """How a run ended."""

    out_dir: Path
    bag: Path
    substructure_code: int | None
    fault: str
    fault_noticed_at: float | None = None
    """``time.monotonic()`` (the system's monotonic clock) when a node's death was noticed."""
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    """Each process started here and its exit code (negative: the signal that killed it, as
    :mod:`subprocess` reports it; ``None``: not reaped; a close that overran: the code the
    process decided, :attr:`close_overruns`). Remote nodes are not in it."""
    peak_memory_mb: dict[str, float] = field(default_factory=dict)
    """Each process's peak resident memory (MB), and its own children's (``<name> children``)."""
    composed: bool = False
    """Whether the loop nodes ran in one process (``loop_container``)."""
    close_overruns: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Each process whose close overran once its run had ended: (the code it decided, the code
    a backstop ended it with). Its result (:attr:`exit_codes`) is the decided code; where its
    threads were is in its log."""

    @property
    def ok(self) -> bool:
        """Finished with every step measured and no fault."""
        return self.substructure_code == ExitCode.OK and not self.fault


def _floats_as_floats(tree: dict[str, Any], prefix: str, floats: set[str]) -> None:
    """Write ``3`` as ``3.0`` where the parameter is a float (ROS 2 refuses an int there)."""
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            _floats_as_floats(value, f'{name}.', floats)
        elif name in floats and isinstance(value, int) and not isinstance(value, bool):
            tree[key] = float(value)


def write_run_config(experiment: Experiment, out: Path) -> None:
    """Copy the experiment file to ``out`` as the nodes read it.

    Its relative file paths are made absolute and the parameters derived from the test (the
    command limits) are added.

    Whole numbers given for float parameters are written as floats, as ``rths`` reads them.

    The paths go into the nodes' own sections: a ``-p`` on the command line would lose to them
    (ROS 2 ranks a node's section in a parameters file above a global override).
    """
    doc = load_yaml(experiment.path.read_text(encoding='utf-8'))
    for key, section in doc.items():
        node = str(key).lstrip('/')
        declared = node_parameters()
        if node in declared or key == WILDCARD:
            specs = declared.get(node) or [s for v in declared.values() for s in v]
            floats = {spec.name for spec in specs if isinstance(spec.default, float)}
            _floats_as_floats(section.get('ros__parameters') or {}, '', floats)
    for node, values in experiment.run_overrides().items():
        key = next((k for k in doc if str(k).lstrip('/') == node), node)
        section = doc.setdefault(key, {})
        params = section.get('ros__parameters') or {}
        section['ros__parameters'] = params
        for dotted, value in values.items():
            parts = dotted.split('.')
            tree = params
            for part in parts[:-1]:
                if not isinstance(tree.get(part), dict):
                    break
                tree = tree[part]
            else:
                tree[parts[-1]] = value
                continue
            params[dotted] = value
    out.write_text(
        f'# {experiment.path} as run (file paths made absolute)\n'
        + yaml.safe_dump(doc, sort_keys=False),
        encoding='utf-8',
    )


class _Progress:
    """A progress bar (on a terminal) fed by the substructure's status (its ``step``)."""

    def __init__(self, status: Path, *, total: int) -> None:
        from tqdm import tqdm

        self._status = status
        self._checked = 0.0
        self._bar = tqdm(total=total, unit='step', file=sys.stderr, disable=None, leave=False)

    def update(self) -> None:
        now = time.monotonic()
        if now - self._checked < 1.0:
            return
        self._checked = now
        step = read_status(self._status).get('step')
        if isinstance(step, int):
            self._bar.update(step - self._bar.n)

    def close(self) -> None:
        self._bar.close()


@dataclass(frozen=True, kw_only=True)
class LiveOptions:
    """``rths run --live``: the recorder's live view.

    Attributes:
        port: The recorder's ``live_port`` (0: any free port, said once the recorder serves).
        host: The recorder's ``live_host`` (``127.0.0.1``: this computer only).

    """

    port: int = 8765
    host: str = '127.0.0.1'

    def parameters(self) -> dict[str, Any]:
        """The recorder's parameters for this view."""
        return {'live': True, 'live_port': int(self.port), 'live_host': str(self.host)}


def set_node_parameters(params_file: Path, node: str, values: dict[str, Any]) -> None:
    """Set ``values`` in ``node``'s section of a parameters file :func:`write_run_config` wrote.

    In the file, not as ``-p``: a ``-p`` would lose to a value the node's section sets.
    """
    text = params_file.read_text(encoding='utf-8')
    head = ''.join(line + '\n' for line in text.splitlines() if line.startswith('#'))
    doc = load_yaml(text) or {}
    key = next((k for k in doc if str(k).lstrip('/') == node), node)
    section = doc.setdefault(key, {}) or {}
    doc[key] = section
    params = section.setdefault('ros__parameters', {}) or {}
    section['ros__parameters'] = params
    params.update(values)
    params_file.write_text(head + yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')


class _LiveNotice:
    """Says once where the recorder's live view is served, or why it is not (its status)."""

    def __init__(self, status: Path, *, say: Callable[[str], None]) -> None:
        self._status = status
        self._say = say
        self._checked = 0.0
        self.done = False

    def update(self) -> None:
        now = time.monotonic()
        if self.done or now - self._checked < 0.5:
            return
        self._checked = now
        found = read_status(self._status)
        if 'live_url' in found:
            self.done = True
            self._say(
                f'live view: {found["live_url"]} (Foxglove: Open connection, Foxglove WebSocket)'
            )
        elif 'live_off' in found:
            self.done = True
            self._say(f'{found["live_off"]}; recording without the live view')


def node_argv(name: str, params_file: Path, overrides: dict[str, Any]) -> list[str]:
    """Command line of one node: ``python -m module --ros-args --params-file F -p k:=v``."""
    argv = [
        sys.executable,
        '-m',
        CONTAINER_MODULE if name == CONTAINER else NODE_MODULES[name],
        '--ros-args',
        '--params-file',
        str(params_file),
    ]
    for key, value in overrides.items():
        argv += ['-p', f'{key}:={json.dumps(value) if isinstance(value, str) else value}']
    return argv


def _ended_early(group: ProcessGroup, name: str, code: int) -> str:
    """The fault of a process that ended before the run: refused (with its reason) or not."""
    if code != ExitCode.REFUSED:
        return f'{name} exited unexpectedly ({describe_exit(code)}); test stopped'
    reason = group.refusal(name) or f'see logs/{name}.log'
    return f'{name} refused its configuration: {reason}'


def describe_exit(code: int) -> str:
    """A process's exit code as said to a user: ``code 1``, ``signal 9``."""
    return f'signal {-code}' if code < 0 else f'code {code}'


def composes(experiment: Experiment, *, remote: frozenset[str] = frozenset()) -> bool:
    """Whether a run's loop nodes go in one process when the user does not say.

    A lock-step run has no clock to wait for: it runs as fast as its messages go, and in one
    process a step is handed from node to node without waking another process (docs/
    performance.md, Today's figures). So lock-step composes unless a node runs on
    another computer; real-time pacing keeps the three processes a lab runs.
    """
    return not remote and experiment.parameters['substructure'].get('pacing') != 'realtime'


def run_experiment(
    experiment: Experiment,
    out_dir: Path,
    *,
    domain_id: int | None = None,
    remote: frozenset[str] = frozenset(),
    compose: bool | None = None,
    live: LiveOptions | None = None,
    say: Callable[[str], None] = print,
) -> RunResult:
    """Run one experiment through the node graph; the bag goes to ``out_dir/bag``.

    The run ends when the substructure exits (finished or aborted), when any other node dies
    (a fault: the rest are stopped, the bag is closed), or on Ctrl-C. Nodes named in
    ``remote`` are not started here: they run on another computer (with the same parameters
    file and ``ROS_DOMAIN_ID``) and the substructure waits for them as for any peer. With
    ``compose`` the three loop nodes run in one process (``loop_container``, its log
    ``logs/loop_container.log``) beside the recorder's; ``False`` runs them as three processes;
    ``None`` chooses (:func:`composes`). With ``live`` the recorder (always a
    process of its own) also serves the run over the Foxglove WebSocket protocol; its address
    (or why it could not serve) is said once the recorder has started.
    """
    unknown = sorted(remote - set(NODE_MODULES) | (remote & {'substructure', 'recorder'}))
    if unknown:
        msg = f'--remote: {unknown[0]!r} cannot run elsewhere (remote: actuator_sim, compensator)'
        raise ValueError(msg)
    if compose and remote:
        msg = '--compose puts the loop nodes in one process: it cannot go with --remote'
        raise ValueError(msg)
    compose = composes(experiment, remote=remote) if compose is None else compose
    domain = domain_id if domain_id is not None else int(os.environ.get('ROS_DOMAIN_ID') or 0)
    with hold_domain(domain, out_dir=out_dir):  # one run per domain on this computer
        if remote:  # discovery reaches other computers: look at the domain itself too
            require_free_domain(domain, expected=remote)
        stale = remove_stale_ports(domain)  # before any node: none of ours is opening one
        if stale:
            ports = 's' * (len(stale) > 1) + ' ' + ', '.join(map(str, stale))
            say(
                f'removed the shared-memory port{ports} of domain {domain}, left by a killed '
                'process (a node opening one would have waited forever)'
            )
        return _run_launched(
            experiment,
            out_dir,
            domain_id=domain_id,
            remote=remote,
            compose=compose,
            live=live,
            say=say,
        )


def _watch(
    group: ProcessGroup,
    master: str,
    loop_processes: list[str],
    progress: _Progress,
    live_notice: _LiveNotice | None,
) -> tuple[int | None, str, float | None]:
    """Watch the run until its master ends or another process dies.

    Returns ``(the master's code, the fault, when it was noticed)``; the progress bar and the
    live notice are kept up meanwhile.
    """
    while True:
        progress.update()
        if live_notice is not None:
            live_notice.update()
        exited = group.exited()
        group.sample_memory()
        if master in exited:
            code = exited[master]
            # Its run ended (finished, aborted) or never began (refused); anything else
            # (killed: a negative code, interrupted by a signal, crashed) is a fault.
            if code not in (ExitCode.OK, ExitCode.ABORTED, ExitCode.REFUSED):
                return (
                    code,
                    f'{master} exited unexpectedly ({describe_exit(code)}); test stopped',
                    (time.monotonic()),
                )
            if code == ExitCode.ABORTED:  # the cause may be a node that is just ending
                fault, noticed = _cause_of_abort(group, master, loop_processes)
                return code, fault, noticed
            return code, '', None
        # The recorder leaves by itself (code 0) once the run has ended and is drained.
        others = {
            n: c
            for n, c in exited.items()
            if n != master and not (n == 'recorder' and c == ExitCode.OK)
        }
        if others:
            name, rc = next(iter(others.items()))
            return None, _ended_early(group, name, rc), time.monotonic()
        time.sleep(0.02)


def _run_launched(
    experiment: Experiment,
    out_dir: Path,
    *,
    domain_id: int | None,
    remote: frozenset[str],
    compose: bool,
    live: LiveOptions | None,
    say: Callable[[str], None],
) -> RunResult:
    """:func:`run_experiment` once its options are checked and its domain is held."""
    loop_processes = [CONTAINER] if compose else ['substructure', 'compensator', 'actuator_sim']
    master = loop_processes[0]
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'logs').mkdir(exist_ok=True)
    bag = out_dir / 'bag'
    params_file = out_dir / 'config.yaml'
    write_run_config(experiment, params_file)
    if live is not None:
        set_node_parameters(params_file, 'recorder', live.parameters())
    status = out_dir / 'status'  # what the nodes tell the launcher (rths_msgs_py.status)
    status.mkdir(exist_ok=True)
    group = ProcessGroup(
        log_dir=out_dir / 'logs',
        env=ros_environment(domain_id, remote=bool(remote)),
        status_dir=status,
    )
    progress_file, live_file = status / 'substructure.json', status / 'recorder.json'
    overrides: dict[str, dict[str, Any]] = {
        'recorder': {'output': str(bag), 'status_file': str(live_file)},
        'substructure': {'expected_recorders': 1, 'status_file': str(progress_file)},
        'compensator': {'expected_recorders': 1},
        'actuator_sim': {'expected_recorders': 1},
        CONTAINER: {'expected_recorders': 1, 'status_file': str(progress_file)},
    }
    names = ['recorder', CONTAINER] if compose else [n for n in NODE_MODULES if n not in remote]
    fault = ''
    noticed: float | None = None
    code: int | None = None
    progress = _Progress(progress_file, total=experiment.plan.steps)
    live_notice = _LiveNotice(live_file, say=say) if live else None
    try:
        for name in names:
            group.start(name, node_argv(name, params_file, overrides.get(name, {})))
        (out_dir / 'processes.json').write_text(
            json.dumps({n: p.pid for n, p in group.processes.items()}, indent=2) + '\n'
        )
        say(
            f'running {experiment.plan.steps} steps at {experiment.rate_hz:g} Hz '
            f'through the node graph{" (loop nodes composed in one process)" if compose else ""}'
            f' (logs in {out_dir / "logs"})'
        )
        code, fault, noticed = _watch(group, master, loop_processes, progress, live_notice)
        if code == ExitCode.REFUSED:
            fault = _ended_early(group, master, code)
        if fault:
            group.stop(loop_processes)
            group.stop(['recorder'])
        elif group.wait('recorder', timeout=30.0) is None:
            fault = 'recorder did not close the bag in time; stopped'
            group.stop(['recorder'])
    except KeyboardInterrupt:
        fault = 'interrupted (SIGINT or SIGTERM); test stopped'
        group.stop(loop_processes)
        group.stop(['recorder'])
    finally:
        progress.close()
        group.close()
    return RunResult(
        out_dir=out_dir,
        bag=bag,
        substructure_code=code,
        fault=fault,
        fault_noticed_at=noticed,
        exit_codes={n: group.exited().get(n) for n in group.processes},
        close_overruns=dict(group.close_overruns),
        peak_memory_mb={n: kb / 1024 for n, kb in group.peak_rss_kb.items()},
        composed=compose,
    )
