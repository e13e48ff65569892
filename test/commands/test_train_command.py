"""`lateral-line train`: an existing bundle is never lost, dropped rows are reported (issue 19)."""

import csv
import shutil

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.bundle import load_bundle
import pytest

SMALL = ['--recordings', '2', '--samples', '120', '--lead-in-s', '2', '--warmup-s', '3']
TRAIN = ['--states', 'alpha', '--sensors', 'alpha=P0,PL1,PR1', '--n-estimators', '3',
         '--max-leaf-nodes', '16', '--cv-splits', '0']


@pytest.fixture(scope='module')
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp('study')
    assert cli.main(['simulate', '--experiment', 'alpha', '--out', str(out), '--seed', '4',
                     *SMALL]) == 0
    return out


def train(data, out, *extra):
    return cli.main(['train', '--data', str(data), '--out', str(out), *TRAIN, *extra])


def test_an_existing_bundle_is_refused_unless_forced(study_dir, tmp_path, capsys):
    out = tmp_path / 'models'
    assert train(study_dir, out) == 0
    (out / 'notes.txt').write_text('keep me')
    capsys.readouterr()
    assert train(study_dir, out) == 1
    error = capsys.readouterr().err
    assert error.count('\n') == 1 and 'not empty' in error and '--force' in error
    assert (out / 'notes.txt').exists() and list(load_bundle(out).models) == ['alpha']
    assert train(study_dir, out, '--force') == 0
    assert not (out / 'notes.txt').exists() and list(load_bundle(out).models) == ['alpha']
    assert sorted(path.name for path in tmp_path.iterdir()) == ['models']


def test_rows_with_nan_pressures_are_reported(study_dir, tmp_path, capsys):
    data = tmp_path / 'data'
    shutil.copytree(study_dir, data)
    with open(data / 'alpha.csv', newline='') as stream:
        rows = list(csv.reader(stream))
    for row in rows[5:12]:
        row[4] = 'nan'
    with open(data / 'alpha.csv', 'w', newline='') as stream:
        csv.writer(stream).writerows(rows)
    assert train(data, tmp_path / 'models') == 0
    assert f'7 of {len(rows) - 1} rows hold NaN' in capsys.readouterr().out


def test_a_dataset_without_pretreatment_json_is_one_line(study_dir, tmp_path, capsys):
    data = tmp_path / 'data'
    shutil.copytree(study_dir, data)
    (data / 'pretreatment.json').unlink()
    assert train(data, tmp_path / 'models') == 1
    error = capsys.readouterr().err  # tqdm's progress bar is on standard error too
    (line,) = [line for line in error.splitlines() if 'error:' in line]
    assert 'pretreatment.json' in line and 'rate_hz' in line and 'Traceback' not in error
