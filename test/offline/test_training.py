"""Training on simulated study files: features, metrics, the train command's bundle."""

import json

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.features import features_from_recording, FeatureSpec
from lateral_line_estimator.estimation.pretreatment import StreamPretreatment
from lateral_line_estimator.estimation.uncertainty import UNCALIBRATED
from lateral_line_estimator.layout import NOMINAL, SENSORS
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.samples import (dataset_features, pretreatment_of,
                                                    recording_groups)
from lateral_line_estimator.offline.training import (CHOICE_TOLERANCE_R2, ForestSettings,
                                                     train_state_model)
from lateral_line_estimator.sim.study import simulate_recording, StudyProtocol
import numpy as np
import pytest

SMALL = ['--recordings', '2', '--samples', '120', '--lead-in-s', '2', '--warmup-s', '3']


@pytest.fixture(scope='module')
def study_dir(tmp_path_factory):
    """Small simulated alpha and d experiments (2 recordings of 120 samples per value)."""
    out = tmp_path_factory.mktemp('study')
    for state in ('alpha', 'd'):
        assert cli.main(['simulate', '--experiment', state, '--out', str(out), '--imu',
                         '--seed', '3', *SMALL]) == 0
    return out


def test_dataset_hpvs_are_what_the_robot_stream_computes():
    protocol = StudyProtocol(recordings=1, samples=50, lead_in_s=1.0, warmup_s=1.0)
    hpv, _, raw = simulate_recording(NOMINAL.replace(alpha=0.5, gamma=0.2), protocol, seed=4)
    stream = StreamPretreatment(protocol.pretreatment)
    stream.start_tare()
    rows = [stream.push(p, a) for p, a in zip(raw.pressure_pa, raw.accel_mps2)]
    assert rows[:protocol.tare_samples] == [None] * protocol.tare_samples
    np.testing.assert_array_equal(np.array(rows[-protocol.samples:]), hpv)


def test_features_follow_recordings_and_sample_order(study_dir):
    dataset = read_dataset(study_dir / 'alpha.csv')
    spec = FeatureSpec('window', ('P0', 'PL1', 'PR1'), window_s=1.0)
    features = dataset_features(dataset, spec, 50.0)
    groups = recording_groups(dataset)
    assert len(np.unique(groups)) == 19 * 2
    rows = np.flatnonzero(groups == groups[500])
    np.testing.assert_array_equal(
        features[rows], features_from_recording(dataset.hpv[rows], dataset.imu[rows], spec, 50.0))
    assert np.isnan(features[rows[:49]]).all() and np.isfinite(features[rows[49:]]).all()


def test_train_state_model_records_both_metrics(study_dir):
    dataset = read_dataset(study_dir / 'alpha.csv')
    spec = FeatureSpec('sample', ('P0', 'PL1', 'PR1', 'PL2'))
    model = train_state_model(dataset, 'alpha', spec, ForestSettings(8, max_leaf_nodes=128),
                              cv_splits=2, dataset_name='alpha.csv')
    in_sample, grouped = model.metrics['in_sample'], model.metrics['grouped_cv']
    assert in_sample['n'] == grouped['n'] == len(dataset)
    # The study's in-sample figure is optimistic; holding out recordings is not.
    assert in_sample['r2'] > grouped['r2'] > 0.5
    assert len(grouped['mae_per_value']) == 19
    assert model.state_min == pytest.approx(-np.pi / 2) and model.unit == 'rad'
    assert model.forest.n_trees == 8 and model.forest.n_features == 4
    np.testing.assert_array_equal(model.feature_min, dataset.hpv[:, [0, 1, 5, 2]].min(axis=0))
    with pytest.raises(ValueError, match='not'):
        train_state_model(dataset, 'd', spec, ForestSettings(2), cv_splits=0)


def test_training_calibrates_the_std_on_held_out_recordings(study_dir):
    dataset = read_dataset(study_dir / 'alpha.csv')
    spec = FeatureSpec('sample', ('P0', 'PL1', 'PR1', 'PL2'))
    model = train_state_model(dataset, 'alpha', spec, ForestSettings(8, max_leaf_nodes=128),
                              cv_splits=2)
    grouped = model.metrics['grouped_cv']
    # Fitted on the out-of-fold errors, so it covers them about as a normal error would.
    assert 0.6 <= grouped['coverage_1std'] <= 0.8
    assert 0.9 <= grouped['coverage_2std'] <= 0.98
    assert model.uncertainty_fit['coverage_1std'] == pytest.approx(grouped['coverage_1std'])
    assert model.uncertainty.scale != 1.0 or model.uncertainty.floor > 0
    mean, std = model.predict_with_std(dataset.hpv[:5, [0, 1, 5, 2]])
    _, tree_std = model.forest.predict_with_std(dataset.hpv[:5, [0, 1, 5, 2]])
    np.testing.assert_allclose(std, np.hypot(model.uncertainty.scale * tree_std,
                                             model.uncertainty.floor))
    uncalibrated = train_state_model(dataset, 'alpha', spec, ForestSettings(2), cv_splits=0)
    assert uncalibrated.uncertainty == UNCALIBRATED
    assert uncalibrated.uncertainty_fit['method'].startswith('none')


def test_train_command_writes_a_loadable_bundle(study_dir, tmp_path, capsys):
    out = tmp_path / 'models'
    assert cli.main(['train', '--data', str(study_dir), '--out', str(out), '--states', 'alpha',
                     'd', '--sensors', 'alpha=P0,PL1,PR1', '--sensors', 'd=P0,PL1,PL2,PR1',
                     '--feature-set', 'd=window', '--window-s', '1.0', '--n-estimators', '6',
                     '--max-leaf-nodes', '64', '--cv-splits', '2']) == 0
    bundle = load_bundle(out)
    assert bundle.simulated is True
    assert bundle.pretreatment == pretreatment_of(read_dataset(study_dir / 'd.csv').metadata)
    assert bundle.models['d'].features == FeatureSpec('window', ('P0', 'PL1', 'PL2', 'PR1'),
                                                      1.0)
    manifest = json.loads((out / 'manifest.json').read_text())
    entry = manifest['states']['alpha']
    assert entry['hyperparameters']['n_estimators'] == 6
    assert entry['hyperparameters']['max_leaf_nodes'] == 64
    assert entry['selection'] == {'source': 'given', 'm_r': 3}
    assert entry['dataset']['file'] == 'alpha.csv'
    assert entry['uncertainty']['std_scale'] == bundle.models['alpha'].uncertainty.scale
    assert entry['uncertainty']['std_floor'] == bundle.models['alpha'].uncertainty.floor
    assert 'out-of-fold' in entry['uncertainty']['method']
    assert manifest['dataset']['pretreatment_json']['seed'] == 3
    assert 'grouped-CV R^2' in capsys.readouterr().out


def test_train_command_keeps_the_best_feature_set_by_grouped_cv(study_dir, tmp_path,
                                                                capsys):
    out = tmp_path / 'models'
    assert cli.main(['train', '--data', str(study_dir), '--out', str(out), '--states', 'd',
                     '--sensors', 'all', '--features', 'all', '--window-s', '1.0',
                     '--n-estimators', '6', '--max-depth', '5', '--cv-splits', '2']) == 0
    entry = json.loads((out / 'manifest.json').read_text())['states']['d']
    choice = entry['selection']['feature_set_choice']
    candidates = choice['candidates']
    assert list(candidates) == ['sample', 'window 1 s', 'window+imu 1 s', 'pooled 1 s']
    best_r2 = max(candidate['grouped_cv_r2'] for candidate in candidates.values())
    chosen = next(name for name, candidate in candidates.items()
                  if candidate['grouped_cv_r2'] >= best_r2 - CHOICE_TOLERANCE_R2)
    assert choice['chosen'] == chosen
    assert candidates[chosen]['feature_set'] == entry['features']['feature_set']
    assert entry['metrics']['grouped_cv']['r2'] == candidates[chosen]['grouped_cv_r2']
    assert entry['hyperparameters']['max_depth'] == 5 and entry['forest']['max_depth'] <= 5
    assert entry['hyperparameters']['algorithm'] == 'random_forest'
    assert entry['hyperparameters']['bootstrap'] is True
    assert capsys.readouterr().out.count('grouped-CV R^2') == 4
    assert cli.main(['train', '--data', str(study_dir), '--out', str(out), '--states', 'd',
                     '--sensors', 'all', '--features', 'all', '--cv-splits', '0']) == 1
    assert 'needs --cv-splits' in capsys.readouterr().err
    # Window lengths are candidates too, per state (--force: out holds the bundle above).
    assert cli.main(['train', '--data', str(study_dir), '--out', str(out), '--force',
                     '--states', 'd', 'alpha', '--sensors', 'all', '--features', 'd=window',
                     '--window-s', '9', '--window-s', 'd=0.8,1.2', '--n-estimators', '4',
                     '--cv-splits', '2']) == 0
    states = json.loads((out / 'manifest.json').read_text())['states']
    assert list(states['d']['selection']['feature_set_choice']['candidates']) == [
        'window 0.8 s', 'window 1.2 s']
    assert states['d']['features']['window_s'] in (0.8, 1.2)
    assert 'feature_set_choice' not in states['alpha']['selection']  # sample: one candidate


def test_sensors_given_for_one_feature_set_only(study_dir, tmp_path, capsys):
    out = tmp_path / 'models'
    assert cli.main(['train', '--data', str(study_dir), '--out', str(out), '--states', 'd',
                     '--features', 'd=window,pooled', '--sensors', 'd=P0',
                     '--sensors', 'd:pooled=all', '--window-s', '1.0', '--n-estimators', '4',
                     '--cv-splits', '2']) == 0
    candidates = json.loads((out / 'manifest.json').read_text())['states']['d'][
        'selection']['feature_set_choice']['candidates']
    assert candidates['window 1 s']['sensors'] == ['P0']
    assert candidates['pooled 1 s']['sensors'] == list(SENSORS)
    capsys.readouterr()
    assert cli.main(['train', '--data', str(study_dir), '--out', str(out), '--states', 'd',
                     '--sensors', 'd:spectrogram=all']) == 1
    assert "unknown feature set 'spectrogram'" in capsys.readouterr().err


def test_extra_trees_train_and_pack_exactly(study_dir, tmp_path):
    out = tmp_path / 'models'
    assert cli.main(['train', '--data', str(study_dir), '--out', str(out), '--states', 'alpha',
                     '--sensors', 'alpha=P0,PL1,PR1,PL2', '--forest', 'extra_trees',
                     '--max-features', '1.0', '--n-estimators', '6', '--cv-splits', '2']) == 0
    bundle = load_bundle(out)
    hyper = bundle.models['alpha'].hyperparameters
    assert hyper['algorithm'] == 'extra_trees' and hyper['max_features'] == 1.0
    assert hyper['split_features'] == 4 and hyper['bootstrap'] is False
    dataset = read_dataset(study_dir / 'alpha.csv')
    model = train_state_model(dataset, 'alpha', bundle.models['alpha'].features,
                              ForestSettings(6, algorithm='extra_trees', max_features=1.0),
                              cv_splits=0)
    rows = dataset.hpv[:50, [0, 1, 5, 2]]
    np.testing.assert_array_equal(model.forest.predict(rows),
                                  bundle.models['alpha'].forest.predict(rows))
    with pytest.raises(ValueError, match='algorithm'):
        ForestSettings(algorithm='boosting')
    with pytest.raises(ValueError, match='fraction'):
        ForestSettings(max_features=3)


def test_train_command_needs_sensors(study_dir, tmp_path, capsys):
    assert cli.main(['train', '--data', str(study_dir), '--out', str(tmp_path),
                     '--states', 'd']) == 1
    assert "no sensors for ['d']" in capsys.readouterr().err


def test_train_on_the_joint_protocol(tmp_path):
    data, out = tmp_path / 'data', tmp_path / 'models'
    assert cli.main(['simulate', '--experiment', 'joint', '--out', str(data), '--imu',
                     '--seed', '5', '--joint-recordings', '6', *SMALL]) == 0
    assert cli.main(['train', '--data', str(data), '--out', str(out), '--protocol', 'joint',
                     '--states', 'alpha', 'gamma', '--sensors', 'all', '--feature-set',
                     'gamma=window+imu', '--window-s', '1.0', '--n-estimators', '5',
                     '--cv-splits', '2']) == 0
    bundle = load_bundle(out)
    assert list(bundle.models) == ['alpha', 'gamma']
    for model in bundle.models.values():
        assert model.dataset['file'] == 'joint.csv' and model.dataset['recordings'] == 6
        assert model.metrics['grouped_cv']['n_splits'] == 2
        assert 'mae_per_value' not in model.metrics['grouped_cv']
    assert bundle.models['gamma'].features.feature_set == 'window+imu'
    states = json.loads((out / 'manifest.json').read_text())['states']
    assert states['alpha']['assumptions'] == []
    assert 'leader stays level' in states['gamma']['assumptions'][0]
