"""``rths benchmark vrths|marths``: the benchmarks under one verb.

The same commands as ``rths vrths`` and ``rths marths`` (their arguments, their outputs), named
as the benchmarks' own documents name them.
"""

from __future__ import annotations

import argparse

from rths_substructure.cli.common import Parser

BENCHMARKS = ('vrths', 'marths')
"""The benchmarks, each the ``rths`` verb of that name."""


def configure(parser: argparse.ArgumentParser) -> None:
    """A sub-command per benchmark, each with its verb's arguments."""
    from rths_substructure.cli.main import VERBS, configure_verb

    sub = parser.add_subparsers(dest='benchmark', required=True, parser_class=Parser)
    for verb in VERBS:
        if verb.name in BENCHMARKS:
            configure_verb(verb, sub.add_parser(verb.name, help=verb.help))
