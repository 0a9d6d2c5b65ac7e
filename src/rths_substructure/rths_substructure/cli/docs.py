"""``rths docs``: write the generated reference pages (``rths docs parameters``)."""

from __future__ import annotations

import argparse
from pathlib import Path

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


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths docs``."""
    parser.add_argument('which', choices=('parameters',), help='the page to generate')
    parser.add_argument('--out', help='file to write (default: print to stdout)')
    parser.set_defaults(func=run_docs)
