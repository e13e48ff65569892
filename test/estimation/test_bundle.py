"""Model bundles: write, load, and every way the loader refuses a broken one."""

import hashlib
import io
import json

from lateral_line_estimator.estimation.bundle import (BundleError, FORMAT_VERSION, load_bundle,
                                                      StateModel)
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.estimation.pretreatment import PretreatmentSettings
from lateral_line_estimator.estimation.uncertainty import StdCalibration, UNCALIBRATED
from lateral_line_estimator.layout import SENSORS
from lateral_line_estimator.offline.bundle_writer import write_bundle, write_manifest_checksum
from lateral_line_estimator.offline.sklearn_forest import pack_sklearn
import numpy as np
import pytest
from sklearn.ensemble import RandomForestRegressor

SPECS = {'alpha': FeatureSpec('sample', ('P0', 'PL1', 'PR1')),
         'A': FeatureSpec('window', ('P0', 'PL2'), window_s=1.0)}


def small_model(state, spec, seed=0):
    rng = np.random.default_rng(seed)
    features = rng.normal(0.0, 5.0, (300, spec.n_features))
    values = 0.1 * features[:, 0] - 0.05 * features[:, -1]
    forest = RandomForestRegressor(n_estimators=4, max_leaf_nodes=16, random_state=seed)
    forest.fit(features, values)
    return StateModel(
        state=state, unit='rad', description='test', features=spec,
        forest=pack_sklearn(forest), feature_min=features.min(axis=0),
        feature_max=features.max(axis=0), state_min=float(values.min()),
        state_max=float(values.max()), metrics={'in_sample': {'r2': 0.9}},
        hyperparameters={'n_estimators': 4, 'max_leaf_nodes': 16},
        selection={'source': 'given'}, dataset={'file': f'{state}.csv'}), forest


@pytest.fixture
def bundle_dir(tmp_path):
    models = {state: small_model(state, spec)[0] for state, spec in SPECS.items()}
    write_bundle(tmp_path, models, PretreatmentSettings(tare_samples=50),
                 {'directory': 'synthetic', 'simulated': True})
    return tmp_path


def read_manifest(path):
    return json.loads((path / 'manifest.json').read_text())


def write_manifest(path, manifest):
    """Write a changed manifest and its checksum, as a careful editor would."""
    (path / 'manifest.json').write_text(json.dumps(manifest))
    write_manifest_checksum(path)


def replace_npz(path, state, change):
    """
    Rewrite ``<state>.npz`` with ``change(arrays)`` applied; fix its checksum.

    ``np.savez`` pickles object arrays by default (numpy 1.26 has no ``allow_pickle``
    argument there and would store one as an array named so).
    """
    with np.load(path / f'{state}.npz') as npz:
        arrays = {key: npz[key] for key in npz.files}
    change(arrays)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    data = buffer.getvalue()
    set_file_bytes(path, state, data)


def set_file_bytes(path, state, data):
    (path / f'{state}.npz').write_bytes(data)
    manifest = read_manifest(path)
    manifest['states'][state]['sha256'] = hashlib.sha256(data).hexdigest()
    write_manifest(path, manifest)


def test_round_trip_keeps_forests_specs_and_settings(bundle_dir):
    bundle = load_bundle(bundle_dir)
    assert list(bundle.models) == ['A', 'alpha']
    assert bundle.simulated is True
    assert bundle.pretreatment == PretreatmentSettings(tare_samples=50)
    manifest = read_manifest(bundle_dir)
    assert manifest['format_version'] == FORMAT_VERSION
    assert set(manifest['software']) >= {'lateral_line_estimator', 'scikit-learn', 'numpy'}
    entry = manifest['states']['alpha']
    assert entry['features'] == {'feature_set': 'sample', 'sensors': ['P0', 'PL1', 'PR1'],
                                 'm_r': 3, 'window_s': None}
    assert entry['sha256'] == hashlib.sha256((bundle_dir / 'alpha.npz').read_bytes()).hexdigest()
    model, forest = small_model('alpha', SPECS['alpha'])
    loaded = bundle.models['alpha']
    assert loaded.features == SPECS['alpha'] and bundle.models['A'].features == SPECS['A']
    np.testing.assert_array_equal(loaded.feature_min, model.feature_min)
    probe = np.random.default_rng(9).normal(0.0, 5.0, (50, 3))
    np.testing.assert_allclose(loaded.predict(probe), forest.predict(probe), rtol=0, atol=1e-9)
    only = load_bundle(bundle_dir, states=['alpha'])
    assert list(only.models) == ['alpha']


def test_std_calibration_round_trips_and_is_checked(bundle_dir):
    assert load_bundle(bundle_dir).models['alpha'].uncertainty == UNCALIBRATED
    manifest = read_manifest(bundle_dir)
    # A bundle written before calibrations existed has no entry: the raw tree spread.
    del manifest['states']['A']['uncertainty']
    manifest['states']['alpha']['uncertainty'] = {'std_scale': 2.5, 'std_floor': 0.01,
                                                  'method': 'by hand'}
    write_manifest(bundle_dir, manifest)
    bundle = load_bundle(bundle_dir)
    assert bundle.models['A'].uncertainty == UNCALIBRATED
    model = bundle.models['alpha']
    assert model.uncertainty == StdCalibration(2.5, 0.01)
    assert model.uncertainty_fit['method'] == 'by hand'
    probe = np.random.default_rng(3).normal(0.0, 5.0, (20, 3))
    mean, std = model.predict_with_std(probe)
    _, tree_std = model.forest.predict_with_std(probe)
    np.testing.assert_allclose(std, np.hypot(2.5 * tree_std, 0.01))
    for bad, problem in (({'std_scale': 0.0, 'std_floor': 0.0}, 'std_scale > 0'),
                         ({'std_scale': 1.0}, 'std_scale > 0'),
                         ({'std_scale': 1.0, 'std_floor': 100.0}, 'implausibly large')):
        manifest['states']['alpha']['uncertainty'] = bad
        write_manifest(bundle_dir, manifest)
        with pytest.raises(BundleError, match=rf'states\.alpha\.uncertainty: .*{problem}'):
            load_bundle(bundle_dir)


def test_npz_files_load_without_pickle(bundle_dir):
    with np.load(bundle_dir / 'alpha.npz', allow_pickle=False) as npz:
        assert {'feature_min', 'feature_max', 'forest_threshold'} <= set(npz.files)


def test_missing_state_file(bundle_dir):
    (bundle_dir / 'A.npz').unlink()
    with pytest.raises(BundleError, match=r'A\.npz: missing state file'):
        load_bundle(bundle_dir)


def test_state_not_in_bundle(bundle_dir):
    with pytest.raises(BundleError, match=r"manifest\.json: no model for state 'gamma'"):
        load_bundle(bundle_dir, states=['gamma'])


def test_checksum_mismatch(bundle_dir):
    data = bytearray((bundle_dir / 'alpha.npz').read_bytes())
    data[-30] ^= 0xFF
    (bundle_dir / 'alpha.npz').write_bytes(bytes(data))
    with pytest.raises(BundleError, match=r'alpha\.npz: checksum mismatch'):
        load_bundle(bundle_dir)


def test_unknown_format_version(bundle_dir):
    manifest = read_manifest(bundle_dir)
    manifest['format_version'] = FORMAT_VERSION + 1
    write_manifest(bundle_dir, manifest)
    with pytest.raises(BundleError, match=r'manifest\.json: unknown format version'):
        load_bundle(bundle_dir)


def test_sensor_the_robot_does_not_have(bundle_dir):
    robot = tuple(name for name in SENSORS if name != 'PL1')
    with pytest.raises(BundleError, match=r"alpha needs sensor\(s\) \['PL1'\]"):
        load_bundle(bundle_dir, available_sensors=robot)
    assert list(load_bundle(bundle_dir, states=['A'], available_sensors=robot).models) == ['A']


def test_unknown_sensor_in_manifest(bundle_dir):
    manifest = read_manifest(bundle_dir)
    manifest['states']['alpha']['features']['sensors'][1] = 'PX9'
    write_manifest(bundle_dir, manifest)
    with pytest.raises(BundleError, match=r'states\.alpha\.features: unknown sensor'):
        load_bundle(bundle_dir)


def test_malformed_manifest_json(bundle_dir):
    (bundle_dir / 'manifest.json').write_text('{"format_version": 1,')
    write_manifest_checksum(bundle_dir)
    with pytest.raises(BundleError, match=r'manifest\.json: malformed JSON'):
        load_bundle(bundle_dir)


def test_missing_manifest(tmp_path):
    with pytest.raises(BundleError, match=r'manifest\.json: missing'):
        load_bundle(tmp_path)


def test_truncated_npz(bundle_dir):
    set_file_bytes(bundle_dir, 'alpha', (bundle_dir / 'alpha.npz').read_bytes()[:200])
    with pytest.raises(BundleError, match=r'alpha\.npz: not a plain-array \.npz'):
        load_bundle(bundle_dir)


def test_pickled_object_array_is_refused(bundle_dir):
    def add_object(arrays):
        arrays['feature_min'] = np.array([object(), 1, 2], dtype=object)

    replace_npz(bundle_dir, 'alpha', add_object)
    with pytest.raises(BundleError, match=r'alpha\.npz: not a plain-array \.npz'):
        load_bundle(bundle_dir)


def test_nan_threshold(bundle_dir):
    def poison(arrays):
        arrays['forest_threshold'][0] = np.nan

    replace_npz(bundle_dir, 'alpha', poison)
    with pytest.raises(BundleError, match=r"alpha\.npz: array 'forest_threshold' holds NaN"):
        load_bundle(bundle_dir)


def test_broken_tree_structure(bundle_dir):
    def cycle(arrays):
        arrays['forest_left'][1] = 0

    replace_npz(bundle_dir, 'alpha', cycle)
    with pytest.raises(BundleError, match=r'alpha\.npz: bad forest arrays'):
        load_bundle(bundle_dir)


def test_feature_count_differs_from_spec(bundle_dir):
    def drop_last_feature(arrays):
        arrays['feature_min'] = arrays['feature_min'][:2]
        arrays['feature_max'] = arrays['feature_max'][:2]

    replace_npz(bundle_dir, 'alpha', drop_last_feature)
    manifest = read_manifest(bundle_dir)
    entry = manifest['states']['alpha']
    with pytest.raises(BundleError, match=r'alpha\.npz: feature_min differs'):
        load_bundle(bundle_dir)
    entry['features']['sensors'] = ['P0', 'PL1']
    entry['features']['m_r'] = 2
    entry['feature_min'], entry['feature_max'] = entry['feature_min'][:2], entry['feature_max'][:2]
    write_manifest(bundle_dir, manifest)
    with pytest.raises(BundleError, match=r'alpha\.npz: the forest takes 3 features, the spec '
                                          r'names 2'):
        load_bundle(bundle_dir)


def test_wrong_unit_and_bad_ranges(bundle_dir):
    manifest = read_manifest(bundle_dir)
    manifest['states']['alpha']['unit'] = 'deg'
    write_manifest(bundle_dir, manifest)
    with pytest.raises(BundleError, match=r"states\.alpha\.unit is 'deg'"):
        load_bundle(bundle_dir)
    manifest['states']['alpha']['unit'] = 'rad'
    manifest['states']['alpha']['state_min'] = 10.0
    write_manifest(bundle_dir, manifest)
    with pytest.raises(BundleError, match=r'bad state range'):
        load_bundle(bundle_dir)


def test_bad_pretreatment_settings(bundle_dir):
    manifest = read_manifest(bundle_dir)
    manifest['pretreatment']['tare_samples'] = 0
    write_manifest(bundle_dir, manifest)
    with pytest.raises(BundleError, match=r'manifest\.json: bad pretreatment settings'):
        load_bundle(bundle_dir)
