"""
Dataset files: the study's per-experiment CSVs, the joint CSV, and pretreatment.json.

A study experiment file ``DIR/<experiment>.csv`` has exactly the columns
``layout.STUDY_COLUMNS`` (``state,value,recording,sample,P0..PR4``): the varied state's
name, its value in SI units, the recording (cross-validation group), the sample index
within the recording, and the nine smoothed HPVs in Pa. The joint file
``DIR/joint.csv`` has ``recording,sample,d,A,f,phi,alpha,beta,gamma,P0..PR4``. Either may
carry ``layout.IMU_COLUMNS`` after the pressures. ``DIR/pretreatment.json`` says how the
HPVs were formed. Simulated data and a researcher's own flume recordings share this
format (docs/datasets.md).
"""

import csv
from dataclasses import dataclass
import io
import json
from pathlib import Path

from lateral_line_estimator.layout import IMU_COLUMNS, SENSORS, STATES, STUDY_COLUMNS
import numpy as np

#: Columns of the joint protocol file, in order.
JOINT_COLUMNS = ('recording', 'sample', *STATES, *SENSORS)

#: Name of the metadata file beside the CSVs.
METADATA_FILE = 'pretreatment.json'

#: Name (stem) of the joint protocol file.
JOINT_EXPERIMENT = 'joint'


class DatasetError(ValueError):
    """A dataset file is malformed; the message names the file and the problem."""


@dataclass(frozen=True)
class Dataset:
    """
    One dataset file as numpy arrays (SI units).

    ``states``: names of the state columns (one for a study file, all seven for joint);
    ``values``: (n,) for a study file, (n, 7) for joint; ``recording``, ``sample``: (n,)
    int; ``hpv``: (n, 9) smoothed HPV in Pa; ``imu``: (n, 6) m/s^2 and rad/s or None;
    ``metadata``: the directory's pretreatment.json ({} when there is none).
    """

    path: Path
    states: tuple
    values: np.ndarray
    recording: np.ndarray
    sample: np.ndarray
    hpv: np.ndarray
    imu: object
    metadata: dict

    @property
    def experiment(self):
        """Return the experiment name (the file's stem: a state name or 'joint')."""
        return self.path.stem

    @property
    def swept(self):
        """
        Return True for a study file: one state on its grid, so MAE per value means something.

        In a joint file every recording draws its own values, so grouping by value would
        give one entry per recording.
        """
        return len(self.states) == 1

    def __len__(self):
        """Return the number of samples (rows)."""
        return len(self.sample)


def _block_lines(block, fmt):
    """
    Return one text line per row of a (n,) or (n, k) block.

    ``fmt`` None writes Python's shortest round-trip text, for state values in SI that
    must read back exactly (0.8, not 0.80000000000000004); otherwise a printf format.
    """
    rows = np.asarray(block, dtype=float).reshape(len(block), -1)
    if fmt is None:
        return [','.join(map(repr, row)) for row in rows.tolist()]
    buffer = io.StringIO()
    np.savetxt(buffer, rows, fmt=fmt, delimiter=',')
    return buffer.getvalue().splitlines()


def _csv_lines(blocks):
    """Return the CSV text of (block, format) pairs placed side by side."""
    columns = [_block_lines(block, fmt) for block, fmt in blocks]
    return ''.join(','.join(parts) + '\n' for parts in zip(*columns))


def _pressure_columns(hpv, imu, count):
    hpv = np.asarray(hpv, dtype=float)
    if hpv.shape != (count, len(SENSORS)):
        raise ValueError(f'hpv must be ({count}, {len(SENSORS)}) Pa, got {hpv.shape}')
    blocks, names = [(hpv, '%.4f')], list(SENSORS)
    if imu is not None:
        imu = np.asarray(imu, dtype=float)
        if imu.shape != (count, len(IMU_COLUMNS)):
            raise ValueError(f'imu must be ({count}, {len(IMU_COLUMNS)}), got {imu.shape}')
        blocks.append((imu, '%.6f'))
        names += IMU_COLUMNS
    return blocks, names


def write_study(path, state, values, recording, sample, hpv, imu=None):
    """
    Write one study experiment file (``layout.STUDY_COLUMNS`` [+ IMU columns]).

    ``values`` (n,) SI; ``recording``, ``sample`` (n,) ints; ``hpv`` (n, 9) Pa;
    ``imu`` (n, 6) or None.
    """
    if state not in STATES:
        raise ValueError(f'unknown state {state!r}; known: {list(STATES)}')
    values = np.asarray(values, dtype=float)
    count = len(values)
    blocks, names = _pressure_columns(hpv, imu, count)
    body = _csv_lines([(values, None), (recording, '%d'), (sample, '%d'), *blocks])
    lines = ''.join(f'{state},{line}\n' for line in body.splitlines())
    header = ','.join([*STUDY_COLUMNS[:4], *names])
    Path(path).write_text(f'{header}\n{lines}', encoding='utf-8')


def write_joint(path, values, recording, sample, hpv, imu=None):
    """Write the joint protocol file; ``values`` is (n, 7) SI in ``layout.STATES`` order."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != len(STATES):
        raise ValueError(f'values must be (n, {len(STATES)}), got {values.shape}')
    blocks, names = _pressure_columns(hpv, imu, len(values))
    body = _csv_lines([(recording, '%d'), (sample, '%d'), (values, None), *blocks])
    header = ','.join([*JOINT_COLUMNS[:2 + len(STATES)], *names])
    Path(path).write_text(f'{header}\n{body}', encoding='utf-8')


def write_metadata(directory, metadata):
    """Write ``DIR/pretreatment.json`` (sorted keys, indented)."""
    path = Path(directory) / METADATA_FILE
    path.write_text(json.dumps(metadata, indent=2, sort_keys=True) + '\n', encoding='utf-8')


def read_metadata(directory):
    """Return ``DIR/pretreatment.json`` as a dict, or {} when there is none."""
    path = Path(directory) / METADATA_FILE
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except json.JSONDecodeError as error:
        raise DatasetError(f'{path}: not valid JSON ({error})') from None
    if not isinstance(data, dict):
        raise DatasetError(f'{path}: expected a JSON object')
    return data


def _check_header(path, header):
    if header[:1] == ['state']:
        expected = list(STUDY_COLUMNS)
    elif header[:1] == ['recording']:
        expected = list(JOINT_COLUMNS)
    else:
        raise DatasetError(f'{path}: first column must be "state" (study file) or "recording" '
                           f'(joint file), got {header[:1]}')
    if header[len(expected):] == list(IMU_COLUMNS):
        expected += IMU_COLUMNS
    if header == expected:
        return expected
    missing = [name for name in expected if name not in header]
    extra = [name for name in header if name not in expected]
    if missing or extra:
        raise DatasetError(f'{path}: columns do not match the format: missing {missing}, '
                           f'unexpected {extra} (expected {",".join(expected)})')
    raise DatasetError(f'{path}: columns out of order: got {",".join(header)}, '
                       f'expected {",".join(expected)}')


def _numeric(path, rows, index, name, integer=False):
    cells = [row[index] for row in rows]
    try:
        column = np.array(cells, dtype=float)
    except ValueError:
        for number, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                raise DatasetError(f'{path}: line {number + 2}, column {name}: '
                                   f'{cell!r} is not a number') from None
        raise
    if integer:
        bad = np.flatnonzero(~np.isfinite(column) | (column != np.round(column)))
        if len(bad):
            raise DatasetError(f'{path}: line {bad[0] + 2}, column {name}: '
                               f'{cells[bad[0]]!r} is not an integer')
        return column.astype(np.int64)
    return column


def read_dataset(path):
    """
    Read a study experiment file or the joint file into a :class:`Dataset`.

    Raises :class:`DatasetError` naming the file and the problem for missing, extra or
    misordered columns, ragged rows, non-numeric cells, or a study file whose state
    column is not one known state.
    """
    path = Path(path)
    try:
        with open(path, newline='', encoding='utf-8') as stream:
            reader = csv.reader(stream)
            header = next(reader, None)
            rows = list(reader)
    except OSError as error:
        raise DatasetError(f'{path}: cannot read ({error.strerror or error})') from None
    if header is None:
        raise DatasetError(f'{path}: empty file (no header)')
    header = [name.strip() for name in header]
    columns = _check_header(path, header)
    for number, row in enumerate(rows):
        if len(row) != len(columns):
            raise DatasetError(f'{path}: line {number + 2} has {len(row)} cells, '
                               f'expected {len(columns)}')
    if not rows:
        raise DatasetError(f'{path}: no data rows')
    position = {name: i for i, name in enumerate(columns)}

    def numeric(names, integer=False):
        return np.column_stack([_numeric(path, rows, position[name], name, integer)
                                for name in names])

    if columns[0] == 'state':
        names = {row[0] for row in rows}
        if len(names) != 1 or next(iter(names)) not in STATES:
            raise DatasetError(f'{path}: the state column must hold one state of '
                               f'{list(STATES)}, found {sorted(names)[:5]}')
        states = (next(iter(names)),)
        values = numeric(['value'])[:, 0]
    else:
        states = STATES
        values = numeric(STATES)
    return Dataset(
        path=path, states=states, values=values,
        recording=numeric(['recording'], integer=True)[:, 0],
        sample=numeric(['sample'], integer=True)[:, 0],
        hpv=numeric(SENSORS),
        imu=numeric(IMU_COLUMNS) if IMU_COLUMNS[0] in position else None,
        metadata=read_metadata(path.parent))
