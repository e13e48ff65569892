"""lateral-line evaluate: a bundle applied to study and joint dataset CSVs."""

import json

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.offline.bundle_writer import write_bundle
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.samples import pretreatment_of
from lateral_line_estimator.offline.training import ForestSettings, train_state_model
import pytest

SMALL = ['--recordings', '1', '--samples', '100', '--lead-in-s', '2', '--warmup-s', '3',
         '--imu']


def simulate(out, *arguments):
    assert cli.main(['simulate', '--out', str(out), *SMALL, *arguments]) == 0


@pytest.fixture(scope='module')
def bundle_and_data(tmp_path_factory):
    """Train a bundle on one seed's alpha and beta files; simulate data of another seed."""
    train_dir = tmp_path_factory.mktemp('train')
    for state in ('alpha', 'beta'):
        simulate(train_dir, '--experiment', state, '--seed', '1')
    models = {}
    for state, sensors in (('alpha', ('P0', 'PL1', 'PR1')), ('beta', ('P0', 'PL1', 'PL2'))):
        dataset = read_dataset(train_dir / f'{state}.csv')
        models[state] = train_state_model(dataset, state, FeatureSpec('sample', sensors),
                                          ForestSettings(10, max_leaf_nodes=256), cv_splits=0)
    bundle_dir = tmp_path_factory.mktemp('bundle')
    metadata = dataset.metadata
    write_bundle(bundle_dir, models, pretreatment_of(metadata),
                 {'directory': train_dir.name, 'simulated': True})
    test_dir = tmp_path_factory.mktemp('test')
    simulate(test_dir, '--experiment', 'alpha', '--seed', '2')
    simulate(test_dir, '--experiment', 'joint', '--seed', '2', '--joint-recordings', '4')
    return bundle_dir, test_dir


def test_json_report_per_state(bundle_and_data, capsys):
    bundle_dir, test_dir = bundle_and_data
    assert cli.main(['evaluate', '--models', str(bundle_dir), '--data', str(test_dir),
                     '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert list(report) == ['alpha', 'beta']
    assert report['alpha']['file'] == 'alpha.csv' and report['alpha']['n'] == 19 * 100
    assert report['beta']['file'] == 'joint.csv' and report['beta']['n'] == 4 * 100
    # Unseen recordings of the alpha experiment (other seed): still a good fit, in rad.
    assert report['alpha']['r2'] > 0.8
    assert 0 < report['alpha']['mae'] < 0.3
    assert len(report['alpha']['mae_per_value']) == 19
    for metrics in report.values():
        assert {'mae', 'r2', 'n', 'coverage_1std', 'coverage_2std', 'in_range'} <= set(metrics)
        assert 0 <= metrics['coverage_1std'] <= metrics['coverage_2std'] <= 1
    # Another seed of the training protocol stays nearly all inside the training range
    # widened by half its span; joint recordings, with every state moving, leave the
    # one-at-a-time range of the beta model.
    assert report['alpha']['in_range'] > 0.95
    assert report['beta']['in_range'] < 0.9
    # Every joint recording has values of its own: no per-value list of one entry each.
    assert 'mae_per_value' not in report['beta']


def test_table_report_and_state_choice(bundle_and_data, capsys):
    bundle_dir, test_dir = bundle_and_data
    assert cli.main(['evaluate', '--models', str(bundle_dir), '--data', str(test_dir),
                     '--states', 'alpha']) == 0
    out = capsys.readouterr().out
    assert 'simulated' in out and 'alpha' in out and 'beta' not in out and 'deg' in out
    assert '<=1std <=2std in range' in out


def test_refuses_data_pretreated_otherwise(bundle_and_data, tmp_path, capsys):
    bundle_dir, _ = bundle_and_data
    simulate(tmp_path, '--experiment', 'alpha', '--seed', '2', '--rate-hz', '40')
    assert cli.main(['evaluate', '--models', str(bundle_dir), '--data', str(tmp_path)]) == 1
    assert 'pretreated at 40.0 Hz' in capsys.readouterr().err


def test_no_matching_files(bundle_and_data, tmp_path, capsys):
    bundle_dir, _ = bundle_and_data
    assert cli.main(['evaluate', '--models', str(bundle_dir), '--data', str(tmp_path)]) == 1
    assert 'no <state>.csv or joint.csv' in capsys.readouterr().err
