"""evaluate --data: a model on IMU features and a dataset without IMU columns (issue 17)."""

from lateral_line_estimator import cli

SMALL = ['--recordings', '2', '--samples', '120', '--lead-in-s', '2', '--warmup-s', '3',
         '--joint-recordings', '4']


def test_a_dataset_without_imu_columns_is_refused_naming_them(tmp_path, capsys):
    with_imu, without_imu, out = tmp_path / 'imu', tmp_path / 'no_imu', tmp_path / 'models'
    assert cli.main(['simulate', '--experiment', 'joint', '--out', str(with_imu), '--imu',
                     '--seed', '5', *SMALL]) == 0
    assert cli.main(['simulate', '--experiment', 'joint', '--out', str(without_imu),
                     '--seed', '6', *SMALL]) == 0
    assert cli.main(['train', '--data', str(with_imu), '--out', str(out), '--protocol', 'joint',
                     '--states', 'gamma', '--sensors', 'all', '--feature-set',
                     'gamma=window+imu', '--window-s', '1.0', '--n-estimators', '3',
                     '--cv-splits', '0']) == 0
    capsys.readouterr()
    assert cli.main(['evaluate', '--models', str(out), '--data', str(without_imu)]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1, error
    assert 'gamma' in error[0] and 'no IMU columns (ax, ay, az, gx, gy, gz)' in error[0]
    assert 'joint.csv' in error[0]
    # The same bundle on a dataset with the IMU columns evaluates.
    assert cli.main(['evaluate', '--models', str(out), '--data', str(with_imu)]) == 0
