"""A lab's own recordings read as desired and measured series (no rclpy).

One reader layer for the files a lab already has: CSV, MATLAB ``.mat`` (v5 through
``scipy.io``, v7.3/HDF5 through ``h5py``) and rosbag2 bags written by other tools (a topic of
``std_msgs/Float64``, ``sensor_msgs/JointState`` or ``geometry_msgs/PointStamped``). Each
becomes the same :class:`LabRecording`: uniform samples of the desired and the measured
displacement at one rate. What is wrong in a file is handled as stated (docs/with_your_lab.md):

* unequal lengths are cut to the shortest, rows where a channel is not a number at the start
  or the end are cut, each with a note;
* a time column with jitter above 1 % of its mean step is resampled linearly onto a uniform
  grid at the mean step's rate, with a note;
* a NaN inside the record, a time that does not increase, a gap (a step above 1.5 median
  steps), a rate that disagrees with the time column by more than 0.1 %, a missing channel or
  fewer than :data:`MIN_SAMPLES` samples are refused, naming the file, the column and the row.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import LARGEST_VALUE

MIN_SAMPLES = 64
"""Fewer samples than this are refused (no delay or spectrum can be estimated)."""
JITTER_TOLERANCE = 0.01
"""A time column whose steps differ from their mean by more than this fraction is resampled."""
GAP_FACTOR = 1.5
"""A time step above this many median steps is a gap: refused (resampling would invent data)."""
RATE_TOLERANCE = 1e-3
"""A stated rate and the time column's may differ by this fraction."""
MAT_SUFFIXES = ('.mat',)
CSV_SUFFIXES = ('.csv', '.tsv', '.txt')
BAG_TYPES = {
    'std_msgs/msg/Float64': 'data',
    'sensor_msgs/msg/JointState': 'position[0]',
    'geometry_msgs/msg/PointStamped': 'point.x',
}
"""The message types a foreign bag's channel may have, and the field that is read."""


class LabDataError(RthsError, ValueError):
    """A recording that cannot be read as stated; the message names the file, field and row."""


@dataclass(frozen=True, kw_only=True)
class Channels:
    """Where the series are in a lab's file.

    Attributes:
        desired: Column (CSV), variable (``.mat``, ``a.b`` for a struct field) or topic (bag)
            of the desired displacement.
        measured: The same for the measured displacement.
        command: Optional: the same for the command sent to the actuator.
        time: Optional time column or variable (s); not used for bags (their stamps are).
        rate_hz: Optional sample rate; needed without a time column, checked against one.

    """

    desired: str
    measured: str
    command: str | None = None
    time: str | None = None
    rate_hz: float | None = None

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            msg = f'--rate: must be a positive rate in Hz, got {self.rate_hz!r}'
            raise LabDataError(msg)
        for name in ('desired', 'measured'):
            if not str(getattr(self, name)).strip():
                msg = f'--{name}: name the column, variable or topic'
                raise LabDataError(msg)

    @property
    def series(self) -> dict[str, str]:
        """Series role to its name in the file (``desired``, ``measured``, ``command``)."""
        out = {'desired': self.desired, 'measured': self.measured}
        if self.command:
            out['command'] = self.command
        return out


@dataclass(frozen=True, kw_only=True)
class LabRecording:
    """Uniform samples of one test from a lab's file."""

    path: Path
    desired: FloatArray = field(repr=False)
    measured: FloatArray = field(repr=False)
    rate_hz: float
    command: FloatArray | None = field(default=None, repr=False)
    notes: tuple[str, ...] = ()

    @property
    def steps(self) -> int:
        """Number of samples."""
        return int(self.desired.size)


def recording_format(path: Path) -> str:
    """``csv``, ``mat`` or ``rosbag2`` by what ``path`` is.

    Raises:
        LabDataError: Not a file or bag folder of these formats.

    """
    if path.is_dir():
        if (
            (path / 'metadata.yaml').is_file()
            or any(path.glob('*.mcap'))
            or any(path.glob('*.db3'))
        ):
            return 'rosbag2'
        msg = f'{path}: a folder but not a rosbag2 bag (no metadata.yaml, .mcap or .db3)'
        raise LabDataError(msg)
    if not path.is_file():
        msg = f'{path}: no such file'
        raise LabDataError(msg)
    suffix = path.suffix.lower()
    if suffix in MAT_SUFFIXES:
        return 'mat'
    if suffix in CSV_SUFFIXES:
        return 'csv'
    if suffix in ('.mcap', '.db3'):
        return 'rosbag2'
    msg = f'{path}: unknown format {suffix!r} (known: .csv, .tsv, .txt, .mat, rosbag2 folders)'
    raise LabDataError(msg)


def read_recording(path: Path, *, channels: Channels) -> LabRecording:
    """Read one test from a lab's file into uniform desired and measured series.

    Raises:
        LabDataError: The first problem, naming the file, the column or variable and the row.

    """
    kind = recording_format(path)
    if kind == 'rosbag2':
        bag = path if path.is_dir() else path.parent
        return _read_bag(bag, channels)
    if kind == 'csv':
        columns, time, where = _read_csv(path, channels)
    else:
        columns, time, where = _read_mat(path, channels)
    return _assemble(path, columns, time=time, channels=channels, where=where)


# --- CSV ------------------------------------------------------------------------------------


def _read_csv(
    path: Path, channels: Channels
) -> tuple[dict[str, tuple[str, FloatArray]], FloatArray | None, Any]:
    """The named columns of a CSV file with a header row (``#`` lines are comments)."""
    raw = path.read_bytes()
    if b'\0' in raw[:4096]:
        msg = f'{path}: a binary file, not a CSV text file'
        raise LabDataError(msg)
    try:
        text = raw.decode('utf-8-sig')
    except UnicodeDecodeError as err:
        msg = f'{path}: not UTF-8 text (byte {err.start}); save the CSV as UTF-8'
        raise LabDataError(msg) from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1) if line.strip()]
    lines = [(n, line) for n, line in lines if not line.lstrip().startswith('#')]
    if len(lines) < 2:
        msg = f'{path}: expected a header row and data rows'
        raise LabDataError(msg)
    try:
        dialect = csv.Sniffer().sniff(lines[0][1], delimiters=',;\t ')
        delimiter = dialect.delimiter
    except csv.Error:
        delimiter = ','
    rows = list(csv.reader(io.StringIO('\n'.join(line for _, line in lines)), delimiter=delimiter))
    header = [h.strip() for h in rows[0]]
    wanted = dict(channels.series)
    if channels.time:
        wanted['time'] = channels.time
    index = {}
    for role, name in wanted.items():
        if name not in header:
            flag = '--time' if role == 'time' else f'--{role}'
            msg = f'{path}: {flag}: no column {name!r} (columns: {", ".join(header)})'
            raise LabDataError(msg)
        index[role] = header.index(name)
    numbers = {role: np.full(len(rows) - 1, np.nan) for role in wanted}
    line_of = [n for n, _ in lines[1:]]
    for r, row in enumerate(rows[1:]):
        for role, col in index.items():
            cell = row[col].strip() if col < len(row) else ''
            if not cell:
                continue  # an empty cell is a missing sample (nan)
            try:
                numbers[role][r] = float(cell)
            except ValueError:
                msg = (
                    f'{path}: column {wanted[role]!r}, line {line_of[r]}: {cell!r} is not a number'
                )
                raise LabDataError(msg) from None
    time = numbers.pop('time', None)
    columns = {role: (wanted[role], values) for role, values in numbers.items()}
    return columns, time, _RowNames(path, 'line', line_of)


# --- MATLAB .mat ----------------------------------------------------------------------------


def _read_mat(
    path: Path, channels: Channels
) -> tuple[dict[str, tuple[str, FloatArray]], FloatArray | None, Any]:
    """The named variables of a v5 (scipy.io) or v7.3 (HDF5, h5py) MAT file."""
    wanted = dict(channels.series)
    if channels.time:
        wanted['time'] = channels.time
    variables = _mat_variables(path)
    values = {}
    for role, name in wanted.items():
        if name not in variables:
            flag = '--time' if role == 'time' else f'--{role}'
            known = ', '.join(sorted(variables)) or 'none'
            msg = f'{path}: {flag}: no variable {name!r} (variables: {known})'
            raise LabDataError(msg)
        values[role] = _vector(path, name, variables[name])
    time = values.pop('time', None)
    columns = {role: (wanted[role], v) for role, v in values.items()}
    return columns, time, _RowNames(path, 'sample', None)


def _mat_variables(path: Path) -> dict[str, Any]:
    """Every numeric array in the file by its dotted name (struct fields as ``a.b``)."""
    import scipy.io

    try:
        doc = scipy.io.loadmat(path, simplify_cells=True)
    except NotImplementedError:  # v7.3: an HDF5 file
        return _hdf5_variables(path)
    except Exception as err:  # scipy raises several types for files that are not MAT
        if _is_hdf5(path):
            return _hdf5_variables(path)
        msg = f'{path}: not a MATLAB .mat file ({type(err).__name__}: {err})'
        raise LabDataError(msg) from None
    out: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for key, sub in value.items():
                walk(f'{prefix}.{key}' if prefix else str(key), sub)
        else:
            out[prefix] = value

    walk('', {k: v for k, v in doc.items() if not k.startswith('__')})
    return out


def _is_hdf5(path: Path) -> bool:
    with path.open('rb') as handle:
        head = handle.read(520)
    return b'\x89HDF\r\n\x1a\n' in head


def _hdf5_variables(path: Path) -> dict[str, Any]:
    import h5py

    out: dict[str, Any] = {}
    try:
        with h5py.File(path, 'r') as handle:

            def visit(name: str, obj: Any) -> None:
                if isinstance(obj, h5py.Dataset) and not name.startswith('#'):
                    out[name.replace('/', '.')] = obj[()]

            handle.visititems(visit)
    except OSError as err:
        msg = f'{path}: cannot read the v7.3 (HDF5) MAT file ({err})'
        raise LabDataError(msg) from None
    return out


def _vector(path: Path, name: str, value: Any) -> FloatArray:
    """A variable as a 1-D float array (a row or column vector)."""
    array = np.asarray(value)
    if array.dtype.kind not in 'biuf':
        msg = f'{path}: variable {name!r} is not a real numeric array (its type is {array.dtype})'
        raise LabDataError(msg)
    if sum(d > 1 for d in array.shape) > 1:
        msg = f'{path}: variable {name!r} has shape {array.shape}; expected a vector'
        raise LabDataError(msg)
    return array.astype(np.float64).ravel()


# --- rosbag2 of other tools -----------------------------------------------------------------


def _read_bag(path: Path, channels: Channels) -> LabRecording:
    """Topics of ``Float64``, ``JointState`` or ``PointStamped``: one sample per message.

    The samples are taken in message order; the rate is ``channels.rate_hz`` or the one of the
    desired topic's stamps (header stamps where the type has them, else when recorded).
    """
    from rosbags.highlevel import AnyReader

    from rths_substructure.recording.bag import TYPESTORE

    if channels.time:
        msg = f'{path}: --time: a bag has no time column (its stamps are used); give --rate'
        raise LabDataError(msg)
    wanted = channels.series
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except Exception as err:  # rosbags raises several unrelated types for damaged bags
        msg = f'{path}: cannot read the bag ({type(err).__name__}: {err})'
        raise LabDataError(msg) from None
    try:
        topics = {c.topic: c for c in reader.connections}
        values: dict[str, list[float]] = {}
        stamps: dict[str, list[int]] = {}
        for role, topic in wanted.items():
            if topic not in topics:
                known = ', '.join(f'{t} ({c.msgtype})' for t, c in sorted(topics.items()))
                msg = f'{path}: --{role}: no topic {topic!r} (topics: {known})'
                raise LabDataError(msg)
            if topics[topic].msgtype not in BAG_TYPES:
                msg = (
                    f'{path}: --{role}: topic {topic!r} is {topics[topic].msgtype}; '
                    f'expected one of {", ".join(BAG_TYPES)}'
                )
                raise LabDataError(msg)
            values[role], stamps[role] = [], []
        by_topic = {topic: role for role, topic in wanted.items()}
        conns = [topics[t] for t in by_topic]
        for n, (conn, stamp, raw) in enumerate(reader.messages(connections=conns), 1):
            role = by_topic[conn.topic]
            message = reader.deserialize(raw, conn.msgtype)
            try:
                value, header = _bag_value(message, conn.msgtype)
            except IndexError:
                msg = f'{path}: topic {conn.topic!r}, message {n}: an empty JointState.position'
                raise LabDataError(msg) from None
            values[role].append(value)
            stamps[role].append(stamp if header is None else header)
    finally:
        reader.close()
    columns = {role: (wanted[role], np.asarray(v, dtype=np.float64)) for role, v in values.items()}
    notes = []
    rate = channels.rate_hz
    if rate is None:
        times = stamps['desired']  # ns, integers: the mean step exactly
        if len(times) < 2 or not times[-1] > times[0]:
            msg = (
                f'{path}: --desired: the stamps of {wanted["desired"]!r} give no rate; give --rate'
            )
            raise LabDataError(msg)
        rate = (len(times) - 1) * 1e9 / (times[-1] - times[0])
        notes.append(f'rate {rate:.6g} Hz from the stamps of {wanted["desired"]} (give --rate)')
    result = _assemble(
        path,
        columns,
        time=None,
        channels=replace(channels, rate_hz=rate),
        where=_RowNames(path, 'message', None),
    )
    return replace(result, notes=(*notes, *result.notes))


def _bag_value(message: Any, msgtype: str) -> tuple[float, int | None]:
    """The sample of one message and its header stamp (ns), if it has one."""
    if msgtype == 'std_msgs/msg/Float64':
        return float(message.data), None
    stamp = int(message.header.stamp.sec) * 1_000_000_000 + int(message.header.stamp.nanosec)
    if msgtype == 'sensor_msgs/msg/JointState':
        return float(message.position[0]), stamp or None
    return float(message.point.x), stamp or None


# --- one series from any of them ------------------------------------------------------------


@dataclass(frozen=True)
class _RowNames:
    """How a row is named in messages: ``line 12`` of a CSV, ``sample 3`` of a MAT file."""

    path: Path
    word: str
    lines: Sequence[int] | None

    def __call__(self, index: int) -> str:
        number = self.lines[index] if self.lines is not None else index + 1
        return f'{self.word} {number}'


def _assemble(
    path: Path,
    columns: dict[str, tuple[str, FloatArray]],
    *,
    time: FloatArray | None,
    channels: Channels,
    where: _RowNames,
) -> LabRecording:
    """Check, cut and (for a jittered time column) resample the series; see the module."""
    notes: list[str] = []
    series = dict(columns)
    if time is not None:
        series['time'] = (str(channels.time), time)
    lengths = {name: values.size for name, values in series.values()}
    n = min(lengths.values())
    if len(set(lengths.values())) > 1:
        notes.append(
            f'cut to {n} samples, the shortest ('
            + ', '.join(f'{name}: {size}' for name, size in lengths.items())
            + ')'
        )
    series = {role: (name, values[:n]) for role, (name, values) in series.items()}
    for name, values in series.values():  # nan is a missing sample; inf and huge are refused
        with np.errstate(invalid='ignore'):
            huge = np.flatnonzero(np.abs(values) > LARGEST_VALUE)
        if huge.size:
            value = values[huge[0]]
            what = 'infinite' if np.isinf(value) else f'{value:g}, beyond +-{LARGEST_VALUE:g}'
            msg = (
                f'{path}: {name!r} at {where(int(huge[0]))} is {what} (a value this large '
                'overflows a double in the analysis)'
            )
            raise LabDataError(msg)
    finite = np.all([np.isfinite(values) for _, values in series.values()], axis=0)
    if not np.any(finite):
        msg = f'{path}: no row where every channel is a number'
        raise LabDataError(msg)
    first = int(np.argmax(finite))
    last = int(n - np.argmax(finite[::-1]))
    if first > 0 or last < n:
        notes.append(f'cut to {where(first)}..{where(last - 1)}: channels not numbers outside it')
    for name, values in series.values():
        bad = np.flatnonzero(~np.isfinite(values[first:last]))
        if bad.size:
            msg = (
                f'{path}: {name!r} is not a number at {where(first + int(bad[0]))} (inside the '
                'record; fill or cut the file there)'
            )
            raise LabDataError(msg)
    series = {role: (name, values[first:last]) for role, (name, values) in series.items()}
    if last - first < MIN_SAMPLES:
        msg = f'{path}: {last - first} samples; need at least {MIN_SAMPLES}'
        raise LabDataError(msg)
    rate = channels.rate_hz
    if time is not None:
        rate, series, note = _uniform(path, series, rate_hz=rate, where=where, offset=first)
        if note:
            notes.append(note)
    if rate is None:
        msg = f'{path}: no rate: give --time COLUMN or --rate HZ'
        raise LabDataError(msg)
    return LabRecording(
        path=path,
        desired=series['desired'][1],
        measured=series['measured'][1],
        command=series['command'][1] if 'command' in series else None,
        rate_hz=float(rate),
        notes=tuple(notes),
    )


def _uniform(
    path: Path,
    series: dict[str, tuple[str, FloatArray]],
    *,
    rate_hz: float | None,
    where: _RowNames,
    offset: int,
) -> tuple[float, dict[str, tuple[str, FloatArray]], str]:
    """The rate of the time column, and the series on a uniform grid (resampled if jittered)."""
    name, t = series.pop('time')
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        row = where(offset + int(bad[0]) + 1)
        msg = f'{path}: time column {name!r} does not increase at {row}'
        raise LabDataError(msg)
    step = float(np.median(dt))
    gaps = np.flatnonzero(dt > GAP_FACTOR * step)
    if gaps.size:
        i = int(gaps[0])
        msg = (
            f'{path}: time column {name!r} has a gap of {dt[i]:.6g} s (about '
            f'{round(dt[i] / step) - 1} samples missing) before {where(offset + i + 1)}; '
            'split the file there'
        )
        raise LabDataError(msg)
    step = float((t[-1] - t[0]) / (t.size - 1))  # the mean step: unbiased under jitter
    rate = 1.0 / step
    if rate_hz is not None and abs(rate - rate_hz) > RATE_TOLERANCE * rate_hz:
        msg = (
            f'{path}: --rate {rate_hz:g} Hz disagrees with time column {name!r} '
            f'({rate:.6g} Hz from its mean step); give one of them'
        )
        raise LabDataError(msg)
    if rate_hz is not None:
        rate, step = rate_hz, 1.0 / rate_hz
    if np.max(np.abs(dt - step)) <= JITTER_TOLERANCE * step:
        return rate, series, ''
    grid = t[0] + step * np.arange(int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    resampled = {role: (n, np.interp(grid, t, values)) for role, (n, values) in series.items()}
    jitter = float(np.max(np.abs(dt - step)) / step)
    note = (
        f'time column {name!r} steps vary up to {100 * jitter:.3g} % of the mean: resampled '
        f'linearly to {rate:.6g} Hz ({grid.size} samples)'
    )
    return rate, resampled, note
