"""``rths docs``: write the generated reference pages (``rths docs parameters``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rths_msgs_py.errors import ExitCode


def run_docs(args: argparse.Namespace) -> int:
    """``rths docs parameters [--out FILE]``: the parameter reference, to FILE or stdout."""
    from rths_substructure.experiment.parameters_doc import parameters_markdown

    text = parameters_markdown()
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding='utf-8')
        print(f'wrote {out}')
    else:
        print(text, end='')
    return ExitCode.OK


def add_command(sub: Any) -> None:
    """Add ``docs`` to the ``rths`` parser."""
    docs = sub.add_parser('docs', help='write the generated reference pages (docs/)')
    docs.add_argument('which', choices=('parameters',), help='the page to generate')
    docs.add_argument('--out', help='file to write (default: print to stdout)')
    docs.set_defaults(func=run_docs)
