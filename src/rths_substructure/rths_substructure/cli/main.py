"""The ``rths`` command-line tool: one module per verb, imported only when its verb is run.

Each verb's module (:data:`VERBS`) has ``configure(parser)``, which adds the verb's arguments
and sets ``func``, the function that runs it; its heavy imports are made in that function, so
``rths param`` (what an operator types during a test) or ``rths --help`` answer at once.

A refused input (bad configuration, missing file) prints one line naming the field and exits
with code 2; a test that did not finish exits with 1 (:class:`~rths_msgs_py.errors.ExitCode`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

from rths_msgs_py.errors import ExitCode
from rths_msgs_py.runtime.domain import DomainInUseError
from rths_substructure.cli.common import Parser
from rths_substructure.cli.options import domain_id


@dataclass(frozen=True, kw_only=True)
class Verb:
    """One ``rths`` verb: its name, its one-line help and where its ``configure`` lives."""

    name: str
    help: str
    configure: str
    """``module:function`` that adds the verb's arguments to its parser."""


VERBS = (
    Verb(
        name='main',
        help='the main job: characterise, identify, design, El Centro RTHS (make run)',
        configure='rths_substructure.cli.main_job:configure',
    ),
    Verb(
        name='run',
        help='run an experiment through the node graph and analyse it',
        configure='rths_substructure.cli.run:configure',
    ),
    Verb(
        name='analyze',
        help="analyse a recorded run (an rths bag, or a lab's CSV, .mat or bag)",
        configure='rths_substructure.cli.analyze:configure',
    ),
    Verb(
        name='identify',
        help='characterise the plant: BLWN tests, ARX by BIC',
        configure='rths_substructure.cli.identify:configure',
    ),
    Verb(
        name='design',
        help='design a compensator into a design file',
        configure='rths_substructure.cli.design:configure',
    ),
    Verb(
        name='export',
        help='export a design file for a lab controller (mat, csv, json, c)',
        configure='rths_compensator.cli:configure_export',
    ),
    Verb(
        name='sweep',
        help="the paper's compensator study (72 FIR + baselines)",
        configure='rths_substructure.cli.sweep:configure',
    ),
    Verb(
        name='table4',
        help="the paper's Table 4 in simulation (Models #1, #2)",
        configure='rths_substructure.cli.table4:configure',
    ),
    Verb(
        name='study',
        help="the paper's RTHS campaign (Section 6.2, Figs. 10-12), or the robustness study",
        configure='rths_substructure.cli.study:configure',
    ),
    Verb(
        name='vrths',
        help='the vRTHS benchmark control problem (4096 Hz)',
        configure='rths_substructure.cli.vrths:configure',
    ),
    Verb(
        name='marths',
        help='the multi-axial RTHS benchmark (maRTHS), in process or through the node graph',
        configure='rths_substructure.cli.marths:configure',
    ),
    Verb(
        name='benchmark',
        help='a benchmark by its name: rths benchmark vrths|marths (as rths vrths, rths marths)',
        configure='rths_substructure.cli.benchmark:configure',
    ),
    Verb(
        name='param',
        help="get, set or list a running node's parameters",
        configure='rths_substructure.cli.param:configure',
    ),
    Verb(
        name='bench',
        help='run benchmarks and print their figures',
        configure='rths_substructure.cli.bench:configure',
    ),
    Verb(
        name='docs',
        help='write the generated reference pages (docs/)',
        configure='rths_substructure.cli.docs:configure',
    ),
)
"""Every verb of ``rths``, in the order ``rths --help`` lists them."""


def configure_verb(verb: Verb, parser: argparse.ArgumentParser) -> None:
    """Import ``verb``'s module and add its arguments to ``parser``."""
    module, _, function = verb.configure.partition(':')
    getattr(importlib.import_module(module), function)(parser)


def build_parser(verb: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``rths``: every verb listed, the arguments of ``verb`` (or all).

    Args:
        verb: The verb about to be parsed: only its module is imported (any other word, such
            as ``--help``, lists the verbs). ``None``: every verb's arguments.

    """
    parser = Parser(prog='rths', description='Real-time hybrid simulation on ROS 2.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=Parser)
    for each in VERBS:
        verb_parser = sub.add_parser(each.name, help=each.help)
        if verb is None or each.name == verb:
            configure_verb(each, verb_parser)
    return parser


def _interrupt(signum: int, frame: object) -> None:
    # The first stop signal stops the run in order; a repeated Ctrl-C must not interrupt
    # that stop, nor the analysis and report of what was recorded.
    signal.signal(signal.SIGINT, _already_stopping)
    signal.signal(signal.SIGTERM, _already_stopping)
    raise KeyboardInterrupt


def _already_stopping(signum: int, frame: object) -> None:
    if not getattr(_already_stopping, 'said', False):
        _already_stopping.said = True  # type: ignore[attr-defined]
        os.write(  # not print(): the handler may run in the middle of one
            sys.stderr.fileno(),
            b'stopping: the nodes are being stopped in order and what was recorded is kept; '
            b'please wait\n',
        )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rths``; SIGINT and SIGTERM stop a run in order."""
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv[0] if argv else None).parse_args(argv)
    refused = _output_refusal(getattr(args, 'out', None))
    if refused:
        print(f'error: --out: {refused}', file=sys.stderr)
        return ExitCode.REFUSED
    if argv[:1] == ['param'] or getattr(args, 'domain_id', 0) is None:
        refused = _environment_domain_refusal()
        if refused:
            print(f'error: {refused}', file=sys.stderr)
            return ExitCode.REFUSED
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        return ExitCode.INTERRUPTED
    except DomainInUseError as err:  # another run on the domain: nothing was started
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    except OSError as err:  # a path the system refused (a file where a folder goes, no room)
        where = f'{err.filename}: ' if err.filename else ''
        print(f'error: {where}{err.strerror or err}', file=sys.stderr)
        return ExitCode.FAILED


def _environment_domain_refusal() -> str:
    """Why the environment's ``ROS_DOMAIN_ID`` cannot be used (empty if it can).

    The nodes take the domain from the environment when ``--domain-id`` is not given; it is
    checked as the option is, before any node starts (an empty value is ROS 2's default).
    """
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return ''
    try:
        domain_id(text)
    except argparse.ArgumentTypeError as err:
        return f'ROS_DOMAIN_ID={text!r} in the environment: {err} (or give --domain-id)'
    return ''


def _output_refusal(out: str | Path | None) -> str:
    """Why ``--out`` cannot be written (empty if it can), checked before anything starts."""
    if not out:
        return ''
    path = Path(out)
    existing = next((p for p in (path, *path.parents) if p.exists()), Path('.'))
    if existing != path and not existing.is_dir():
        return f'{path}: {existing} is a file, not a folder'
    folder = existing if existing.is_dir() else existing.parent
    pseudo = _pseudo_filesystem(folder)
    if pseudo:
        mount, kind = pseudo
        return (
            f"{path}: {mount} is a {kind} pseudo-filesystem (the kernel's, not a disk): a "
            "run's files cannot be written there; choose a folder on a disk"
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        return f'{path}: {folder} is not writable'
    return ''


PSEUDO_FILESYSTEMS = frozenset(
    {'proc', 'sysfs', 'devtmpfs', 'devpts', 'cgroup', 'cgroup2', 'debugfs', 'tracefs',
     'securityfs', 'pstore', 'bpf', 'configfs', 'fusectl', 'mqueue', 'hugetlbfs', 'efivarfs',
     'binfmt_misc', 'autofs', 'rpc_pipefs', 'nsfs'}
)  # fmt: skip
"""Filesystem types that hold the kernel's objects, where no file of a run can be written."""


def _pseudo_filesystem(folder: Path) -> tuple[str, str] | None:
    """The mount point and type of ``folder``'s filesystem if it is a pseudo-filesystem."""
    try:
        mounts = Path('/proc/self/mounts').read_text(encoding='utf-8').splitlines()
    except OSError:  # no /proc: nothing to tell
        return None
    target = str(folder.resolve())
    best: tuple[str, str] | None = None
    for line in mounts:
        fields = line.split()
        if len(fields) < 3:
            continue
        mount = fields[1].replace('\\040', ' ')
        inside = target == mount or target.startswith(mount.rstrip('/') + '/')
        if inside and (best is None or len(mount) > len(best[0])):
            best = (mount, fields[2])
    return best if best is not None and best[1] in PSEUDO_FILESYSTEMS else None


if __name__ == '__main__':
    sys.exit(main())
