"""``lateral-line simulate``: row counts, exact columns, groups, metadata, determinism."""

import json

from lateral_line_estimator.cli import build_parser, main
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.layout import (IMU_COLUMNS, NOMINAL, STATE_SPECS, STATES,
                                           STUDY_COLUMNS)
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.samples import dataset_features, recording_groups
import numpy as np
import pytest

SMALL = ['--samples', '12', '--lead-in-s', '1', '--warmup-s', '3']


def simulate(out, *options):
    return main(['simulate', '--out', str(out), *SMALL, *options])


def test_one_experiment_rows_columns_and_groups(tmp_path):
    assert simulate(tmp_path, '--experiment', 'd', '--recordings', '2') == 0
    path = tmp_path / 'd.csv'
    assert path.read_text().splitlines()[0] == ','.join(STUDY_COLUMNS)
    dataset = read_dataset(path)
    grid = STATE_SPECS['d'].grid
    assert len(dataset) == len(grid) * 2 * 12
    assert sorted(set(dataset.values)) == list(grid), 'values read back exactly'
    assert sorted(set(dataset.recording)) == list(range(len(grid) * 2))
    for recording in set(dataset.recording):
        rows = dataset.recording == recording
        assert len(set(dataset.values[rows])) == 1, 'a recording holds one value'
        assert dataset.sample[rows].tolist() == list(range(12))
    # HPVs are flow pressure: the tare removed atmosphere and hydrostatics.
    assert np.abs(dataset.hpv).max() < 60
    # Stagnation (15.3 Pa) raised by the fin's mean jet: about 31 Pa over the d grid.
    assert 20 < dataset.hpv[:, 0].mean() < 45, 'the nose sees stagnation plus the jet'
    two = [dataset.hpv[dataset.recording == r] for r in (0, 1)]
    assert not np.allclose(two[0], two[1]), 'recordings of one value differ'

    metadata = json.loads((tmp_path / 'pretreatment.json').read_text())
    assert metadata['simulated'] is True
    assert metadata['experiments'] == {'d': {'file': 'd.csv', 'rows': len(dataset),
                                             'recordings': 14}}
    assert metadata['smoothing'] == {'sigma_s': 0.04, 'width_sigmas': 3.0}
    assert metadata['tare_samples'] == 50 and metadata['warmup_samples_dropped'] == 150
    assert metadata['nominal']['A'] == pytest.approx(STATE_SPECS['A'].nominal)
    assert dataset.metadata == metadata


def test_all_writes_seven_files_identical_to_single_runs(tmp_path):
    assert simulate(tmp_path / 'all', '--experiment', 'all', '--recordings', '1') == 0
    counts = {name: len(read_dataset(tmp_path / 'all' / f'{name}.csv')) for name in STATES}
    assert counts == {name: len(STATE_SPECS[name].grid) * 12 for name in STATES}
    assert simulate(tmp_path / 'one', '--experiment', 'phi', '--recordings', '1') == 0
    assert (tmp_path / 'one' / 'phi.csv').read_text() == \
        (tmp_path / 'all' / 'phi.csv').read_text()
    metadata = json.loads((tmp_path / 'all' / 'pretreatment.json').read_text())
    assert set(metadata['experiments']) == set(STATES)


def test_imu_columns_and_seed(tmp_path):
    assert simulate(tmp_path / 'a', '--experiment', 'gamma', '--recordings', '1', '--imu') == 0
    path = tmp_path / 'a' / 'gamma.csv'
    assert path.read_text().splitlines()[0] == ','.join(STUDY_COLUMNS + IMU_COLUMNS)
    dataset = read_dataset(path)
    gamma = dataset.values
    # The accelerometer's y over z gives the roll of each recording.
    roll = np.arctan2(dataset.imu[:, 1], dataset.imu[:, 2])
    assert roll == pytest.approx(gamma, abs=0.01)
    assert simulate(tmp_path / 'b', '--experiment', 'gamma', '--recordings', '1',
                    '--seed', '1') == 0
    other = read_dataset(tmp_path / 'b' / 'gamma.csv')
    assert not np.allclose(other.hpv, dataset.hpv)


def test_joint_draws_every_state_inside_its_grid(tmp_path):
    assert simulate(tmp_path, '--experiment', 'joint', '--joint-recordings', '4') == 0
    dataset = read_dataset(tmp_path / 'joint.csv')
    assert len(dataset) == 4 * 12
    assert dataset.values.shape == (48, 7)
    for column, name in enumerate(STATES):
        grid = STATE_SPECS[name].grid
        assert np.all(dataset.values[:, column] >= min(grid))
        assert np.all(dataset.values[:, column] <= max(grid))
    per_recording = [dataset.values[dataset.recording == r] for r in range(4)]
    assert all(np.ptp(rows, axis=0).max() == 0 for rows in per_recording)
    assert len({tuple(rows[0]) for rows in per_recording}) == 4


def test_joint_states_draws_that_many_states_and_keeps_the_others_nominal(tmp_path):
    assert simulate(tmp_path / 'all', '--experiment', 'joint', '--joint-recordings', '6') == 0
    assert simulate(tmp_path / 'two', '--experiment', 'joint', '--joint-recordings', '6',
                    '--joint-states', '2') == 0
    every, two = (read_dataset(tmp_path / name / 'joint.csv') for name in ('all', 'two'))
    nominal = NOMINAL.as_array()
    moved = ~np.isclose(two.values, nominal)
    assert np.all(moved.sum(axis=1) == 2)
    assert len({tuple(row) for row in moved}) > 1  # which two varies per recording
    # The drawn states keep the values the full draw gives the same recording.
    np.testing.assert_array_equal(two.values[moved], every.values[moved])
    metadata = json.loads((tmp_path / 'two' / 'pretreatment.json').read_text())
    assert metadata['experiments']['joint']['drawn_states'] == 2


def test_joint_stepped_recordings_step_once_under_the_physics_of_both_states(tmp_path):
    assert simulate(tmp_path / 'held', '--experiment', 'joint', '--joint-recordings', '3',
                    '--imu') == 0
    assert simulate(tmp_path / 'stepped', '--experiment', 'joint', '--joint-recordings', '3',
                    '--joint-stepped', '6', '--imu') == 0
    held, stepped = (read_dataset(tmp_path / name / 'joint.csv') for name in ('held', 'stepped'))
    first = stepped.recording < 3
    np.testing.assert_array_equal(stepped.hpv[first], held.hpv)
    np.testing.assert_array_equal(stepped.values[first], held.values)
    assert stepped.metadata['experiments']['joint']['stepped_recordings'] == 6
    # One recording each (the cross-validation keeps it whole), stepping at most once.
    assert len(np.unique(recording_groups(stepped))) == 9
    steps = []
    for recording in range(3, 9):
        rows = stepped.recording == recording
        values = stepped.values[rows]
        changes = np.flatnonzero(np.any(np.diff(values, axis=0) != 0, axis=1))
        assert len(changes) <= 1
        steps.extend(changes + 1)
        for column, name in enumerate(STATES):
            grid = STATE_SPECS[name].grid
            assert min(grid) <= values[:, column].min() <= values[:, column].max() <= max(grid)
        # The follower's roll, from the accelerometer (its noise and turn-on bias about
        # 0.15 deg each), follows each row's label; two draws lie 30 deg apart on average.
        roll = np.arctan2(stepped.imu[rows, 1], stepped.imu[rows, 2])
        assert roll == pytest.approx(values[:, STATES.index('gamma')], abs=0.02)
    assert len(steps) >= 4 and len(set(steps)) > 1, 'steps at different kept samples'
    # Windows reach back over the step: a stepped recording warms up once, not per state.
    spec = FeatureSpec('window', ('P0', 'PL1', 'PR1'), window_s=0.1)
    features = dataset_features(stepped, spec, 50.0)
    for recording in range(3, 9):
        rows = features[stepped.recording == recording]
        assert np.isnan(rows[:4]).all() and np.isfinite(rows[4:]).all()
    assert simulate(tmp_path / 'bad', '--experiment', 'd', '--joint-stepped', '2') == 1
    assert simulate(tmp_path / 'bad', '--experiment', 'joint', '--joint-stepped', '-1') == 1


def test_joint_with_study_adds_the_study_recordings_with_all_seven_values(tmp_path):
    assert simulate(tmp_path / 'joint', '--experiment', 'joint', '--joint-recordings', '3',
                    '--recordings', '1', '--joint-with-study') == 0
    assert simulate(tmp_path / 'study', '--experiment', 'all', '--recordings', '1') == 0
    joint = read_dataset(tmp_path / 'joint' / 'joint.csv')
    grid_values = sum(len(spec.grid) for spec in STATE_SPECS.values())
    assert len(np.unique(joint.recording)) == 3 + grid_values
    entry = joint.metadata['experiments']['joint']
    assert entry['recordings'] == 3 + grid_values and entry['study_recordings'] == grid_values
    # After the random draws come the study files' recordings, in STATES order: the same
    # HPVs, labelled with the swept value and every other state at its nominal value.
    nominal = np.array([STATE_SPECS[name].nominal for name in STATES])
    rows = joint.recording >= 3
    studies = [read_dataset(tmp_path / 'study' / f'{name}.csv') for name in STATES]
    np.testing.assert_array_equal(joint.hpv[rows], np.vstack([s.hpv for s in studies]))
    expected = np.repeat(nominal[None], rows.sum(), axis=0)
    start = 0
    for column, study in enumerate(studies):
        expected[start:start + len(study), column] = study.values
        start += len(study)
    np.testing.assert_allclose(joint.values[rows], expected, rtol=0, atol=1e-12)
    assert simulate(tmp_path / 'bad', '--experiment', 'd', '--joint-with-study') == 1


def test_config_override_and_conflicting_directory(tmp_path, capsys):
    config = tmp_path / 'fast.yaml'
    config.write_text('flow_speed_mps: 0.25\n')
    assert simulate(tmp_path / 'fast', '--experiment', 'A', '--recordings', '1',
                    '--config', str(config)) == 0
    assert simulate(tmp_path / 'slow', '--experiment', 'A', '--recordings', '1') == 0
    fast = read_dataset(tmp_path / 'fast' / 'A.csv')
    slow = read_dataset(tmp_path / 'slow' / 'A.csv')
    still_nose = (fast.values == 0.0)
    # Stagnation pressure rho U^2 / 2: 31.2 Pa at 0.25 m/s, 15.3 Pa at 0.175 m/s.
    assert fast.hpv[still_nose, 0].mean() == pytest.approx(31.2, abs=1.5)
    assert slow.hpv[still_nose, 0].mean() == pytest.approx(15.3, abs=1.5)
    assert fast.metadata['simulator']['flow_speed_mps'] == 0.25

    assert simulate(tmp_path / 'slow', '--experiment', 'f', '--recordings', '1') == 0
    assert set(read_dataset(tmp_path / 'slow' / 'f.csv').metadata['experiments']) == {'A', 'f'}
    capsys.readouterr()
    assert simulate(tmp_path / 'slow', '--experiment', 'd', '--recordings', '1',
                    '--seed', '3') == 1
    assert 'seed' in capsys.readouterr().err


@pytest.mark.parametrize('options, message', [
    (['--experiment', 'joint', '--joint-recordings', '0'], 'joint-recordings'),
    (['--experiment', 'joint', '--joint-states', '8'], 'joint-states'),
    (['--experiment', 'd', '--recordings', '0'], 'recordings'),
    (['--experiment', 'd', '--warmup-s', '0.02'], 'smoothing window'),
])
def test_bad_options_fail_with_a_message(tmp_path, capsys, options, message):
    assert simulate(tmp_path, *options) == 1
    assert message in capsys.readouterr().err
    assert not list(tmp_path.glob('*.csv'))


def test_help_explains_every_option_with_units():
    parser = build_parser()
    subparsers = next(action for action in parser._actions if action.dest == 'command')
    text = subparsers.choices['simulate'].format_help()
    for option in ('--experiment', '--out', '--seed', '--recordings', '--samples', '--rate-hz',
                   '--config', '--imu', '--joint-recordings', '--joint-with-study',
                   '--joint-states',
                   '--lead-in-s', '--warmup-s'):
        assert option in text
    for unit in ('Hz', 'in s', 'm/s^2', 'rad/s'):
        assert unit in text
