"""A compensator design exported for a lab's own controller: MATLAB/Simulink, CSV, JSON, C.

The design's transfer function ``G = num/den`` (powers of ``z^-1`` at the loop rate) is written
exactly, in one of :data:`FORMATS`:

* ``mat`` (MATLAB v5, :func:`scipy.io.savemat`): ``Numerator`` and ``Denominator``, padded with
  trailing zeros to the same length so that one pair of vectors is right both for a Simulink
  *Discrete Filter* block (ascending powers of ``z^-1``) and for a *Discrete Transfer Fcn*
  block (descending powers of ``z``: ``sum b_k z^-k = z^-(N-1) sum b_k z^(N-1-k)``); ``Ts``
  (s), ``rate_hz``, ``type``; an FIR design's filter ``H`` as ``taps``; a design with a
  feedback filter also ``FeedbackNumerator`` and ``FeedbackDenominator`` (padded alike).
* ``csv``: the columns ``array,index,value``, one number a row: ``Ts`` and ``rate_hz`` (index
  0), then ``num``, ``den``, ``taps``, ``feedback_num``, ``feedback_den`` (those the design
  has), unpadded, each value printed so that it reads back exactly.
* ``json``: ``type``, ``rate_hz``, ``Ts``, ``num``, ``den`` (``taps``, ``feedback_num``,
  ``feedback_den``), ``parameters`` and the report's scalar figures (``report``; a non-finite
  figure is ``null``).
* ``c``: ``PREFIX.h`` and ``PREFIX.c`` (C99, no heap): the coefficients divided by ``den[0]``
  as ``static const double`` arrays printed exactly, a state struct ``PREFIX_state`` of fixed
  size, and the direct form II transposed filter ``PREFIX_reset`` / ``PREFIX_step``. A design
  with a feedback filter gets a second set, ``PREFIX_feedback_state``,
  ``PREFIX_feedback_reset`` and ``PREFIX_feedback_step``: the command is then
  ``PREFIX_feedback_step(&fb, PREFIX_step(&ff, desired) - measured)``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from rths_compensator.design.compensator_design import (
    CompensatorDesign,
    CompensatorError,
    read_design,
)
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import number_field, read_mapping

FORMATS = ('mat', 'csv', 'json', 'c')
"""The export formats."""
DEFAULT_NAME = 'rths_compensator'
"""The C export's prefix (file names, types, functions) unless another is given."""
CSV_COLUMNS = ('array', 'index', 'value')
"""The CSV export's header."""

_C99_KEYWORDS = (
    'auto break case char const continue default do double else enum extern float for goto if '
    'inline int long register restrict return short signed sizeof static struct switch typedef '
    'union unsigned void volatile while _Bool _Complex _Imaginary'
)
C_KEYWORDS = frozenset(_C99_KEYWORDS.split())
"""C99's keywords, which a prefix cannot be."""
_C_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


class ExportError(RthsError, ValueError):
    """A design that cannot be exported as asked; the message names the option or file."""


def check_c_name(name: str) -> str:
    """``name`` if it can prefix the C export's files, types and functions.

    Raises:
        ExportError: Not a C identifier (a letter, then letters, digits and underscores; a
            leading underscore is reserved in C), or a C keyword.

    """
    if not _C_NAME.fullmatch(name) or name in C_KEYWORDS:
        msg = (
            f'--name: {name!r} is not a C identifier (a letter, then letters, digits or '
            'underscores; not a C keyword)'
        )
        raise ExportError(msg)
    return name


def _check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        msg = f'--format: {fmt!r} is not one of {", ".join(FORMATS)}'
        raise ExportError(msg)
    return fmt


def default_target(design_file: Path, *, fmt: str) -> Path:
    """Where an export goes by default: beside the design file.

    ``comp.yaml`` gives ``comp.mat``, ``comp.csv``, ``comp.json``; for ``c`` the design
    file's folder (the files are named by the prefix).

    Raises:
        ExportError: An unknown format.

    """
    if _check_format(fmt) == 'c':
        return design_file.parent
    return design_file.with_suffix(f'.{fmt}')


def export_targets(*, fmt: str, out: Path, name: str = DEFAULT_NAME) -> list[Path]:
    """The files an export writes, checked before anything is written.

    Args:
        fmt: One of :data:`FORMATS`.
        out: The file (``mat``, ``csv``, ``json``) or the folder (``c``) to write.
        name: The C export's prefix.

    Raises:
        ExportError: An unknown format, a bad prefix, or a target that is a folder (a file
            for ``c``).

    """
    if _check_format(fmt) == 'c':
        check_c_name(name)
        if out.exists() and not out.is_dir():
            msg = f'{out}: is a file; the C export writes {name}.h and {name}.c into a folder'
            raise ExportError(msg)
        targets = [out / f'{name}.h', out / f'{name}.c']
    else:
        targets = [out]
    for target in targets:
        if target.is_dir():
            msg = f'{target}: is a folder, not a file to write'
            raise ExportError(msg)
    return targets


def read_design_file(
    path: Path, *, known_types: Collection[str] | None = None
) -> CompensatorDesign:
    """Read and check a design file at the rate it states.

    ``known_types``: as :func:`~rths_compensator.design.compensator_design.read_design`.

    Raises:
        CompensatorError: Missing file, bad field (named), unstable filter.

    """
    doc = read_mapping(
        path,
        error=CompensatorError,
        missing='{path}: no such design file',
        shape='a mapping with type, rate_hz, num, den',
    )
    rate = number_field(doc, 'rate_hz', file=path, error=CompensatorError, minimum=0, above=True)
    return read_design(path, rate_hz=rate, known_types=known_types)


def fir_taps(design: CompensatorDesign) -> FloatArray | None:
    """An FIR design's filter ``H`` (its report's ``h``), ``None`` for another design.

    Raises:
        ExportError: The report's ``h`` is not a list of finite numbers.

    """
    raw = design.report.get('h')
    if raw is None:
        return None
    try:
        taps = np.asarray(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        taps = np.array([np.nan])
    if taps.size == 0 or not np.all(np.isfinite(taps)):
        msg = f'{design.type}: report.h: must be a list of finite numbers'
        raise ExportError(msg)
    return taps


def coefficient_arrays(design: CompensatorDesign) -> dict[str, FloatArray]:
    """The design's coefficient vectors, unpadded.

    ``num``, ``den`` and those it has of ``taps``, ``feedback_num``, ``feedback_den``.
    """
    arrays = {'num': np.asarray(design.num, float), 'den': np.asarray(design.den, float)}
    taps = fir_taps(design)
    if taps is not None:
        arrays['taps'] = taps
    if design.has_feedback:
        arrays['feedback_num'] = np.asarray(design.feedback_num, float)
        arrays['feedback_den'] = np.asarray(design.feedback_den, float)
    return arrays


def padded(num: FloatArray, den: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``num`` and ``den`` with trailing zeros to the same length (the same filter)."""
    n = max(num.size, den.size)
    return np.pad(num, (0, n - num.size)), np.pad(den, (0, n - den.size))


def mat_variables(design: CompensatorDesign) -> dict[str, Any]:
    """The variables of the ``mat`` export (row vectors, ``type`` a char array)."""
    numerator, denominator = padded(design.num, design.den)
    variables: dict[str, Any] = {
        'Numerator': numerator,
        'Denominator': denominator,
        'Ts': 1.0 / design.rate_hz,
        'rate_hz': float(design.rate_hz),
        'type': design.type,
    }
    taps = fir_taps(design)
    if taps is not None:
        variables['taps'] = taps
    if design.has_feedback:
        fb_num, fb_den = padded(design.feedback_num, design.feedback_den)
        variables['FeedbackNumerator'] = fb_num
        variables['FeedbackDenominator'] = fb_den
    return variables


def csv_text(design: CompensatorDesign) -> str:
    """The ``csv`` export: ``array,index,value`` rows, ``Ts`` and ``rate_hz`` first."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    writer.writerow(CSV_COLUMNS)
    writer.writerow(['Ts', 0, repr(1.0 / design.rate_hz)])
    writer.writerow(['rate_hz', 0, repr(float(design.rate_hz))])
    for array, values in coefficient_arrays(design).items():
        writer.writerows([array, i, repr(float(v))] for i, v in enumerate(values))
    return buffer.getvalue()


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _scalars(mapping: dict[str, Any]) -> dict[str, Any]:
    return {
        str(k): _finite_or_none(float(v) if isinstance(v, np.floating) else v)
        for k, v in mapping.items()
        if isinstance(v, (bool, int, float, str, np.floating))
    }


def json_document(design: CompensatorDesign) -> dict[str, Any]:
    """The ``json`` export: type, rate, ``Ts``, the coefficients, parameters, report figures."""
    doc: dict[str, Any] = {
        'type': design.type,
        'rate_hz': float(design.rate_hz),
        'Ts': 1.0 / design.rate_hz,
    }
    doc |= {k: [float(v) for v in a] for k, a in coefficient_arrays(design).items()}
    doc['parameters'] = _scalars(design.parameters)
    doc['report'] = _scalars(design.report)
    return doc


def _c_array(name: str, values: FloatArray) -> str:
    body = ''.join(f'    {float(v)!r},\n' for v in values)
    return f'static const double {name}[{len(values)}] = {{\n{body}}};\n'


def _c_section(prefix: str, num: FloatArray, den: FloatArray, what: str) -> tuple[str, str]:
    """The header and source text of one filter ``num/den`` under ``prefix``.

    The coefficients are divided by ``den[0]`` and padded to one length ``ORDER + 1``; the
    filter is direct form II transposed, its arithmetic in the order of
    :func:`scipy.signal.lfilter`'s.
    """
    b, a = padded(num / den[0], den / den[0])
    order = b.size - 1
    upper = prefix.upper()
    size = f'{upper}_ORDER' if order else '1'
    header = (
        f'/* {what}: {num.size} numerator, {den.size} denominator coefficients */\n'
        f'#define {upper}_ORDER {order}\n'
        '\n'
        f'/** The state of {prefix}_step (fixed size): {prefix}_reset() it before the first '
        'step. */\n'
        'typedef struct {\n'
        f'    double z[{size}]; /* the delays of direct form II transposed */\n'
        f'}} {prefix}_state;\n'
        '\n'
        '/** Zero the state: the filter at rest. */\n'
        f'void {prefix}_reset({prefix}_state *s);\n'
        '/** One sample: the output for the input x. */\n'
        f'double {prefix}_step({prefix}_state *s, double x);\n'
    )
    note = '' if den[0] == 1.0 else f' (den[0] = {float(den[0])!r})'
    source = (
        f'/* {what}: num and den divided by den[0]{note}, padded to {upper}_ORDER + 1 */\n'
        + _c_array(f'{prefix}_b', b)
        + _c_array(f'{prefix}_a', a)
        + f'\nvoid {prefix}_reset({prefix}_state *s)\n'
        '{\n'
        '    int i;\n'
        f'    for (i = 0; i < {size}; ++i) {{\n'
        '        s->z[i] = 0.0;\n'
        '    }\n'
        '}\n\n'
        f'double {prefix}_step({prefix}_state *s, double x)\n'
        '{\n'
    )
    if order == 0:
        return header, source + (
            f'    (void)s;\n    (void){prefix}_a;\n    return {prefix}_b[0] * x;\n}}\n'
        )
    source += f'    const double y = s->z[0] + {prefix}_b[0] * x;\n'
    if order > 1:
        source += (
            '    int i;\n'
            f'    for (i = 0; i < {upper}_ORDER - 1; ++i) {{\n'
            f'        s->z[i] = s->z[i + 1] + x * {prefix}_b[i + 1] - y * {prefix}_a[i + 1];\n'
            '    }\n'
        )
    source += (
        f'    s->z[{upper}_ORDER - 1] =\n'
        f'        x * {prefix}_b[{upper}_ORDER] - y * {prefix}_a[{upper}_ORDER];\n'
        '    return y;\n'
        '}\n'
    )
    return header, source


def c_sources(design: CompensatorDesign, *, name: str = DEFAULT_NAME) -> tuple[str, str]:
    """The ``c`` export's header and source text.

    Args:
        design: The design.
        name: The prefix of the files, types, functions and macros.

    Raises:
        ExportError: ``name`` is not a C identifier.

    """
    check_c_name(name)
    upper = name.upper()
    sections = [_c_section(name, design.num, design.den, f'G = num/den ({design.type})')]
    usage = [
        f' *     {name}_state s;',
        f' *     {name}_reset(&s);',
        f' *     each sample: u = {name}_step(&s, desired);',
    ]
    if design.has_feedback:
        sections.append(
            _c_section(
                f'{name}_feedback',
                design.feedback_num,
                design.feedback_den,
                'the feedback filter G_C = feedback_num/feedback_den',
            )
        )
        usage = [
            f' *     {name}_state s;',
            f' *     {name}_feedback_state fb;',
            f' *     {name}_reset(&s);',
            f' *     {name}_feedback_reset(&fb);',
            ' *     each sample, measured the last measurement (that of the previous command):',
            f' *     u = {name}_feedback_step(&fb, {name}_step(&s, desired) - measured);',
        ]
    header = (
        f'/* {name}.h: the rths compensator {design.type!r} at {design.rate_hz:g} Hz '
        '(C99, no heap).\n'
        ' *\n'
        ' * Transfer functions in powers of z^-1, run in direct form II transposed:\n'
        + '\n'.join(usage)
        + '\n */\n'
        f'#ifndef {upper}_H\n'
        f'#define {upper}_H\n\n'
        f'#define {upper}_RATE_HZ {float(design.rate_hz)!r}\n'
        f'#define {upper}_TS {1.0 / design.rate_hz!r} /* sample time (s) */\n\n'
        + '\n'.join(h for h, _ in sections)
        + f'\n#endif /* {upper}_H */\n'
    )
    source = (
        f'/* {name}.c: the rths compensator {design.type!r} at {design.rate_hz:g} Hz. */\n'
        f'#include "{name}.h"\n\n' + '\n'.join(src for _, src in sections)
    )
    return header, source


def _write(path: Path, data: str | bytes) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, bytes):
            path.write_bytes(data)
        else:
            path.write_text(data, encoding='utf-8')
    except OSError as err:
        msg = f'{path}: cannot write ({err.strerror or err})'
        raise ExportError(msg) from None


def export_design(
    design: CompensatorDesign, *, fmt: str, out: Path, name: str = DEFAULT_NAME
) -> list[Path]:
    """Write ``design`` in the format ``fmt``; return the files written.

    Args:
        design: The design (checked: finite, stable).
        fmt: One of :data:`FORMATS`.
        out: The file to write (``mat``, ``csv``, ``json``) or the folder (``c``).
        name: The C export's prefix (``PREFIX.h``, ``PREFIX.c``, ``PREFIX_step`` ...).

    Raises:
        ExportError: An unknown format, a bad prefix, a target that is a folder or cannot be
            written.

    """
    targets = export_targets(fmt=fmt, out=out, name=name)
    if fmt == 'mat':
        from scipy.io import savemat

        buffer = io.BytesIO()
        savemat(buffer, mat_variables(design), format='5', oned_as='row')
        _write(out, buffer.getvalue())
    elif fmt == 'csv':
        _write(out, csv_text(design))
    elif fmt == 'json':
        text = json.dumps(json_document(design), indent=2, allow_nan=False)
        _write(out, text + '\n')
    else:
        header, source = c_sources(design, name=name)
        _write(targets[0], header)
        _write(targets[1], source)
    return targets
