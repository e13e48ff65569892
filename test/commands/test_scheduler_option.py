"""
``--scheduler local:2`` of analyze, train and size-study: the same results as without.

Each command runs twice on a small simulated study, in this process and on a
LocalCluster on loopback; the forests must match byte for byte and every number of
analysis.json and size_study.json must be equal (timings and the workers aside).
"""

import json

from lateral_line_estimator.cli import main
import pytest
from support.simulated_study import simulate_small_study

pytestmark = pytest.mark.distributed

CLUSTER = ('--scheduler', 'local:2')
#: analysis.json keys that say when, how fast and where the analysis ran.
RUN_FACTS = {'created_utc', 'wall_time_s', 'cpu_time_s', 'load_average_1min', 'n_jobs',
             'scheduler'}


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    return simulate_small_study(tmp_path_factory.mktemp('study'))


def _twice(tmp_path, command, *options):
    """Run ``command`` without and with the cluster; return the two output directories."""
    outs = tmp_path / 'here', tmp_path / 'cluster'
    for out, extra in zip(outs, ((), CLUSTER)):
        assert main([command, '--out', str(out), *options, *extra]) == 0
    return outs


def test_analyze_gives_the_same_numbers_on_a_cluster(study, tmp_path):
    here, cluster = _twice(tmp_path, 'analyze', '--data', str(study), '--quick',
                           '--methods', 'RF', 'REG', '--folds', '2', '--no-progress')
    local, remote = (json.loads((out / 'analysis.json').read_text()) for out in (here, cluster))
    assert remote['scheduler'] == 'local:2' and remote['n_jobs'] == 2
    assert 'scheduler' not in local
    assert ({key: value for key, value in local.items() if key not in RUN_FACTS}
            == {key: value for key, value in remote.items() if key not in RUN_FACTS})
    assert set(local['experiments']) == {'f', 'beta'}
    assert 'with n_jobs = 2 on the Dask scheduler local:2' in (cluster / 'report.md').read_text()


def test_train_writes_the_same_forests_on_a_cluster(study, tmp_path):
    here, cluster = _twice(tmp_path, 'train', '--data', str(study), '--states', 'f', 'beta',
                           '--sensors', 'all', '--n-estimators', '10', '--cv-splits', '2',
                           '--features', 'sample,window', '--window-s', '0.1,0.2')
    for state in ('f', 'beta'):
        assert (here / f'{state}.npz').read_bytes() == (cluster / f'{state}.npz').read_bytes()
    local, remote = (json.loads((out / 'manifest.json').read_text()) for out in (here, cluster))
    local.pop('created_utc'), remote.pop('created_utc')
    assert local == remote
    choice = local['states']['f']['selection']['feature_set_choice']
    assert len(choice['candidates']) == 3  # sample and two windows, all fitted


def test_size_study_gives_the_same_curves_on_a_cluster(study, tmp_path):
    here, cluster = _twice(tmp_path, 'size-study', '--data', str(study), '--states', 'f',
                           '--sensors', 'f=P0,PL1,PR1', '--trees', '50', '100', '--limits',
                           '8:None', 'None:None', '--cv-splits', '2')
    local, remote = ((out / 'size_study.json').read_text() for out in (here, cluster))
    assert local == remote and len(json.loads(local)['curves']['f']) == 4


def test_a_wrong_scheduler_is_one_line_and_exit_1(study, tmp_path, capsys):
    assert main(['train', '--data', str(study), '--out', str(tmp_path), '--states', 'f',
                 '--sensors', 'all', '--scheduler', 'local:none']) == 1
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "'local:N'" in error
