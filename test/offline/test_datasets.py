"""Dataset CSVs: exact columns, round trip, and errors naming the file and the problem."""

import json

from lateral_line_estimator.layout import IMU_COLUMNS, STATES, STUDY_COLUMNS
from lateral_line_estimator.offline.datasets import (DatasetError, JOINT_COLUMNS, METADATA_FILE,
                                                     read_dataset, write_joint, write_metadata,
                                                     write_study)
import numpy as np
import pytest

ROWS = 6


def study_arrays(seed=0):
    rng = np.random.default_rng(seed)
    return {'values': np.repeat([-0.1, 0.25], 3), 'recording': np.repeat([0, 1], 3),
            'sample': np.tile([0, 1, 2], 2), 'hpv': rng.normal(0, 5, (ROWS, 9)),
            'imu': rng.normal(0, 1, (ROWS, 6))}


def test_study_file_has_exactly_the_study_columns_and_round_trips(tmp_path):
    arrays = study_arrays()
    path = tmp_path / 'alpha.csv'
    write_study(path, 'alpha', arrays['values'], arrays['recording'], arrays['sample'],
                arrays['hpv'])
    assert path.read_text().splitlines()[0] == ','.join(STUDY_COLUMNS)
    assert path.read_text().splitlines()[1].startswith('alpha,-0.1,0,0,')
    dataset = read_dataset(path)
    assert dataset.experiment == 'alpha' and dataset.states == ('alpha',)
    assert len(dataset) == ROWS
    np.testing.assert_array_equal(dataset.values, arrays['values'])
    assert dataset.recording.tolist() == arrays['recording'].tolist()
    assert dataset.sample.tolist() == arrays['sample'].tolist()
    np.testing.assert_allclose(dataset.hpv, arrays['hpv'], atol=5e-5)
    assert dataset.imu is None
    assert dataset.metadata == {}


def test_imu_columns_follow_the_study_columns(tmp_path):
    arrays = study_arrays()
    path = tmp_path / 'beta.csv'
    write_study(path, 'beta', **arrays)
    assert path.read_text().splitlines()[0] == ','.join(STUDY_COLUMNS + IMU_COLUMNS)
    dataset = read_dataset(path)
    np.testing.assert_allclose(dataset.imu, arrays['imu'], atol=5e-7)


def test_joint_file_round_trips_with_metadata(tmp_path):
    arrays = study_arrays()
    values = np.random.default_rng(1).uniform(-1, 1, (ROWS, 7))
    path = tmp_path / 'joint.csv'
    write_joint(path, values, arrays['recording'], arrays['sample'], arrays['hpv'],
                arrays['imu'])
    write_metadata(tmp_path, {'simulated': True, 'rate_hz': 50.0})
    assert path.read_text().splitlines()[0] == ','.join(JOINT_COLUMNS + IMU_COLUMNS)
    dataset = read_dataset(path)
    assert dataset.states == STATES
    assert dataset.values.shape == (ROWS, 7)
    np.testing.assert_array_equal(dataset.values, values)
    assert dataset.metadata == {'simulated': True, 'rate_hz': 50.0}


def write_text(tmp_path, name, lines):
    path = tmp_path / name
    path.write_text('\n'.join(lines) + '\n')
    return path


HEADER = ','.join(STUDY_COLUMNS)
ROW = 'd,0.015,3,7,' + ','.join(['1.5'] * 9)


@pytest.mark.parametrize('lines, message', [
    ([HEADER.replace(',PR4', ''), ROW.rsplit(',', 1)[0]], r"missing \['PR4'\]"),
    ([HEADER + ',extra', ROW + ',1'], r"unexpected \['extra'\]"),
    ([HEADER.replace('recording,sample', 'sample,recording'), ROW], 'out of order'),
    ([HEADER.replace('state', 'name'), ROW], 'first column'),
    ([HEADER, ROW.replace('1.5', 'abc', 1)], 'line 2, column P0'),
    ([HEADER, ROW, ROW.replace(',3,7,', ',3,x,')], 'line 3, column sample'),
    ([HEADER, ROW.replace(',3,7,', ',3.5,7,')], 'column recording.*not an integer'),
    ([HEADER, ROW + ',2'], 'line 2 has 14 cells'),
    ([HEADER, ROW, 'A' + ROW[1:]], 'one state'),
    ([HEADER, 'yaw' + ROW[1:]], 'one state'),
    ([HEADER], 'no data rows'),
])
def test_reader_errors_name_the_file_and_the_problem(tmp_path, lines, message):
    path = write_text(tmp_path, 'd.csv', lines)
    with pytest.raises(DatasetError, match=message) as error:
        read_dataset(path)
    assert str(path) in str(error.value)


def test_reader_errors_for_missing_file_and_bad_metadata(tmp_path):
    with pytest.raises(DatasetError, match='cannot read'):
        read_dataset(tmp_path / 'nothing.csv')
    path = write_text(tmp_path, 'd.csv', [HEADER, ROW])
    (tmp_path / METADATA_FILE).write_text('{not json')
    with pytest.raises(DatasetError, match=METADATA_FILE):
        read_dataset(path)
    (tmp_path / METADATA_FILE).write_text(json.dumps({'rate_hz': 50.0}))
    assert read_dataset(path).metadata == {'rate_hz': 50.0}
