"""The forest-size study: chunked growth, sizes, and the choice of limits."""

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.offline.size_study import choose_limits, size_curve
import numpy as np
import pytest


def test_size_curve_grows_with_trees_and_leaves():
    rng = np.random.default_rng(0)
    features = rng.normal(size=(200, 3))
    values = features[:, 0] + 0.5 * np.sin(2 * features[:, 1]) + rng.normal(0, 0.1, 200)
    folds = np.repeat(np.arange(10), 20) % 2
    rows = size_curve(features, values, folds, FeatureSpec('sample', ('P0', 'PL1', 'PR1')),
                      tree_counts=(50, 100), size_limits=((8, None), (None, 3), (None, None)))
    assert [(row['max_leaf_nodes'], row['max_depth'], row['n_estimators']) for row in rows] == [
        (8, None, 50), (8, None, 100), (None, 3, 50), (None, 3, 100), (None, None, 50),
        (None, None, 100)]
    small, _, shallow, _, _, full = rows
    assert small['n_nodes'] == 50 * 15
    assert shallow['depth'] == 3 and shallow['n_nodes'] <= 50 * 15 < full['n_nodes']
    assert full['size_mb'] > 10 * small['size_mb'] > 0
    assert full['r2'] > small['r2'] > 0.5


def test_choose_limits_takes_the_smallest_point_within_tolerance():
    def row(trees, leaves, r2, size):
        return {'n_estimators': trees, 'max_leaf_nodes': leaves, 'r2': r2, 'size_mb': size}

    curves = {'A': [row(500, None, 0.99, 100.0), row(100, 256, 0.985, 2.0),
                    row(100, 64, 0.95, 0.5)],
              'f': [row(500, None, 0.97, 50.0), row(100, 256, 0.968, 3.0),
                    row(100, 64, 0.969, 0.4)]}
    choice = choose_limits(curves, budget_mb=25.0)
    assert (choice['n_estimators'], choice['max_leaf_nodes']) == (100, 256)
    assert choice['total_mb'] == 5.0 and choice['within_budget']
    assert choice['worst_r2_loss'] == pytest.approx(0.005)
    assert choose_limits(curves, tolerance=0.001)['max_leaf_nodes'] is None


def test_size_study_command_measures_the_feature_specs_of_a_bundle(tmp_path):
    import json

    from lateral_line_estimator import cli
    data, models, out = tmp_path / 'data', tmp_path / 'models', tmp_path / 'out'
    assert cli.main(['simulate', '--experiment', 'alpha', '--out', str(data), '--imu',
                     '--seed', '3', '--recordings', '2', '--samples', '80', '--lead-in-s',
                     '2', '--warmup-s', '3']) == 0
    assert cli.main(['train', '--data', str(data), '--out', str(models), '--states', 'alpha',
                     '--sensors', 'alpha=P0,PL1,PR1', '--n-estimators', '5',
                     '--cv-splits', '2']) == 0
    assert cli.main(['size-study', '--data', str(data), '--out', str(out), '--models',
                     str(models), '--states', 'alpha', '--trees', '50', '--limits', '8:3',
                     'None:None', '--cv-splits', '2']) == 0
    result = json.loads((out / 'size_study.json').read_text())
    assert result['specs']['alpha']['sensors'] == ['P0', 'PL1', 'PR1']
    limits = [(row['max_leaf_nodes'], row['max_depth']) for row in result['curves']['alpha']]
    assert limits == [(8, 3), (None, None)]
    assert '8 leaves, depth 3' in (out / 'size_study.md').read_text()
    assert (out / 'size_study.png').stat().st_size > 1000
