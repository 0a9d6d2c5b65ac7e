"""``rths table4``: the paper's Table 4 in simulation (Models #1 and #2, no compensation).

The work is done in :mod:`rths_substructure.studies.table4`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rths_msgs_py.errors import ExitCode


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths table4``."""
    parser.add_argument('--duration', type=float, default=20.0, help='length of each test (s)')
    parser.add_argument('--out', help='write the table to this Markdown file')
    parser.set_defaults(func=cmd_table4)


def cmd_table4(args: argparse.Namespace) -> int:
    """``rths table4``."""
    from rths_substructure.studies.table4 import table4_markdown, table4_rows

    table = table4_markdown(table4_rows(duration_s=args.duration))
    print(table)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(
            '# Table 4 in simulation (no compensation, BLWN 0.2 in)\n\n' + table + '\n',
            encoding='utf-8',
        )
    return ExitCode.OK
