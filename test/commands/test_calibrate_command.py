"""``lateral-line calibrate``: stds fitted on held-out recordings, forests untouched."""

import json

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.offline.bundle_writer import write_bundle
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.samples import pretreatment_of
from lateral_line_estimator.offline.training import ForestSettings, train_state_model
import pytest

SMALL = ['--samples', '100', '--lead-in-s', '2', '--warmup-s', '3', '--imu']


def simulate(out, *options):
    assert cli.main(['simulate', '--out', str(out), *SMALL, *options]) == 0


@pytest.fixture(scope='module')
def bundle_and_data(tmp_path_factory):
    """Return a small uncalibrated alpha bundle and two held-out alpha sets (other seeds)."""
    train_dir = tmp_path_factory.mktemp('train')
    simulate(train_dir, '--experiment', 'alpha', '--seed', '1')
    dataset = read_dataset(train_dir / 'alpha.csv')
    model = train_state_model(dataset, 'alpha', FeatureSpec('sample', ('P0', 'PL1', 'PR1')),
                              ForestSettings(10, max_leaf_nodes=256), cv_splits=0)
    bundle_dir = tmp_path_factory.mktemp('bundle')
    write_bundle(bundle_dir, {'alpha': model}, pretreatment_of(dataset.metadata),
                 {'directory': train_dir.name, 'simulated': True})
    held_out = [tmp_path_factory.mktemp(f'held_out_{seed}') for seed in (2, 3)]
    for directory, seed in zip(held_out, (2, 3)):
        simulate(directory, '--experiment', 'alpha', '--seed', str(seed), '--recordings', '3')
    return bundle_dir, held_out


def test_calibration_on_held_out_recordings_covers_other_ones(bundle_and_data, tmp_path,
                                                              capsys):
    bundle_dir, (fit_dir, check_dir) = bundle_and_data
    out = tmp_path / 'calibrated'
    assert cli.main(['calibrate', '--models', str(bundle_dir), '--data', str(fit_dir),
                     '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'alpha' in printed and 'within 1 std' in printed
    before, after = load_bundle(bundle_dir).models['alpha'], load_bundle(out).models['alpha']
    assert (out / 'alpha.npz').read_bytes() == (bundle_dir / 'alpha.npz').read_bytes()
    assert after.uncertainty != before.uncertainty
    assert f'held-out recordings ({fit_dir.name}/alpha.csv)' in after.uncertainty_fit['method']
    assert 0.6 <= after.uncertainty_fit['coverage_1std'] <= 0.8
    # On a third seed the calibrated stds cover the errors about as a normal error would.
    assert cli.main(['evaluate', '--models', str(out), '--data', str(check_dir),
                     '--json']) == 0
    report = json.loads(capsys.readouterr().out)['alpha']
    assert 0.5 <= report['coverage_1std'] <= 0.85 and report['coverage_2std'] >= 0.85


def test_an_existing_bundle_is_replaced_only_when_forced(bundle_and_data, tmp_path, capsys):
    bundle_dir, (fit_dir, _) = bundle_and_data
    out = tmp_path / 'copy'
    assert cli.main(['calibrate', '--models', str(bundle_dir), '--data', str(fit_dir),
                     '--out', str(out)]) == 0
    assert cli.main(['calibrate', '--models', str(out), '--data', str(fit_dir),
                     '--out', str(out)]) == 1
    assert 'not empty' in capsys.readouterr().err
    assert cli.main(['calibrate', '--models', str(out), '--data', str(fit_dir),
                     '--out', str(out), '--force']) == 0
    assert cli.main(['calibrate', '--models', str(out), '--data', str(tmp_path / 'none'),
                     '--out', str(tmp_path / 'x')]) == 1
    assert 'no <state>.csv or joint.csv' in capsys.readouterr().err
