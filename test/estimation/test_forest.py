"""The packed forest evaluator against real scikit-learn forests."""

from pathlib import Path
import subprocess
import sys

from hypothesis import given, settings, strategies as st
from lateral_line_estimator.estimation import forest_eval
from lateral_line_estimator.estimation.forest import ForestSet, PackedForest
from lateral_line_estimator.layout import STATES
from lateral_line_estimator.offline.sklearn_forest import pack_sklearn, to_sklearn
import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor
from sklearn.tree import DecisionTreeRegressor

TOLERANCE = 1e-9

#: scikit-learn's own finiteness check sums the inputs, which overflows for +-3e38.
SKLEARN_OVERFLOW = pytest.mark.filterwarnings(
    'ignore:invalid value encountered in reduce:RuntimeWarning')


def synthetic(n_samples, n_features, seed):
    """Return smooth-ish (X, y): a few Pa-scale features driven by one state value."""
    rng = np.random.default_rng(seed)
    state = rng.uniform(-1.0, 1.0, n_samples)
    columns = np.arange(n_features)
    X = (20.0 * np.sin(state[:, None] * (1.0 + 0.4 * columns) + columns)
         + rng.normal(0.0, 2.0, (n_samples, n_features)))
    return X, state + 0.05 * rng.normal(size=n_samples)


def fitted(n_features, seed=0, n_samples=600, **kwargs):
    """Return a small bootstrapped forest and its training inputs."""
    X, y = synthetic(n_samples, n_features, seed)
    params = {'n_estimators': 12, 'max_features': max(1, n_features // 3),
              'random_state': seed, **kwargs}
    return RandomForestRegressor(**params).fit(X, y), X


@pytest.fixture(scope='module')
def forests():
    """Forests of 1, 3 and 9 features, plus a best-first one with max_leaf_nodes."""
    return {
        'one': fitted(1, seed=1),
        'three': fitted(3, seed=2),
        'nine': fitted(9, seed=3),
        'capped': fitted(9, seed=4, n_estimators=8, max_leaf_nodes=32),
    }


def at_thresholds(model, n_features):
    """Return inputs lying exactly on, and one float32 step around, every threshold."""
    thresholds = np.concatenate([tree.tree_.threshold[tree.tree_.children_left >= 0]
                                 for tree in model.estimators_])
    nearest = thresholds.astype(np.float32)
    values = np.concatenate([
        thresholds, nearest,
        np.nextafter(nearest, np.float32(np.inf)), np.nextafter(nearest, np.float32(-np.inf))])
    rng = np.random.default_rng(7)
    return np.stack([rng.permutation(values) for _ in range(n_features)], axis=1)


def inputs_for(name, model, X):
    """Return every kind of probe input: training, random, on thresholds, far outside."""
    rng = np.random.default_rng(11)
    n_features = X.shape[1]
    far = np.array([1e30, -1e30, 3e38, -3e38, 1e6, -1e6])
    return np.concatenate([
        X[:200],
        rng.uniform(X.min() - 10, X.max() + 10, (300, n_features)),
        at_thresholds(model, n_features),
        rng.choice(far, (60, n_features)),
    ])


@SKLEARN_OVERFLOW
@pytest.mark.parametrize('name', ['one', 'three', 'nine', 'capped'])
def test_predictions_equal_scikit_learn(forests, name):
    model, X = forests[name]
    packed = pack_sklearn(model)
    probe = inputs_for(name, model, X)
    per_tree = np.stack([tree.predict(probe.astype(np.float32)) for tree in model.estimators_],
                        axis=1)
    assert np.max(np.abs(packed.predict(probe) - model.predict(probe))) <= TOLERANCE
    assert np.max(np.abs(packed.tree_predictions(probe) - per_tree)) <= TOLERANCE
    mean, std = packed.predict_with_std(probe)
    assert np.max(np.abs(mean - model.predict(probe))) <= TOLERANCE
    assert np.max(np.abs(std - per_tree.std(axis=1))) <= TOLERANCE
    assert std.max() > 0


def test_threshold_rounding_matters(forests):
    """A float32 input just above a float64 threshold must go right, as in scikit-learn."""
    model, X = forests['nine']
    tree = model.estimators_[0].tree_
    thresholds = tree.threshold[tree.children_left >= 0]
    nearest = thresholds.astype(np.float32)
    assert np.any(nearest.astype(np.float64) > thresholds), 'no threshold to probe'
    probe = at_thresholds(model, X.shape[1])
    naive = []
    for x in probe.astype(np.float32):
        node = 0
        while tree.children_left[node] >= 0:
            goes_left = x[tree.feature[node]] <= np.float32(tree.threshold[node])
            node = tree.children_left[node] if goes_left else tree.children_right[node]
        naive.append(tree.value[node, 0, 0])
    exact = model.estimators_[0].predict(probe.astype(np.float32))
    assert not np.array_equal(np.array(naive), exact), 'the probe does not tell the rules apart'
    packed = pack_sklearn(model.estimators_[0])
    assert np.max(np.abs(packed.predict(probe) - exact)) <= TOLERANCE


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_float32_at_most_is_the_largest_float32_not_above(threshold):
    rounded = forest_eval._float32_at_most(np.array([threshold]))[0]
    assert rounded.dtype == np.float32
    assert float(rounded) <= threshold
    with np.errstate(over='ignore'):
        above = np.nextafter(rounded, np.float32(np.inf))
    assert float(above) > threshold


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-60.0, 60.0, width=32), min_size=9, max_size=9))
def test_random_points_equal_scikit_learn(forests, point):
    model, _ = forests['capped']
    packed = pack_sklearn(model)
    assert abs(packed.predict(np.array(point))[0] - model.predict([point])[0]) <= TOLERANCE


def test_single_tree_tree_list_and_extra_trees():
    X, y = synthetic(300, 3, seed=5)
    tree = DecisionTreeRegressor(random_state=0).fit(X, y)
    assert np.max(np.abs(pack_sklearn(tree).predict(X) - tree.predict(X))) == 0
    trees = [DecisionTreeRegressor(max_depth=4, random_state=s).fit(X, y) for s in range(3)]
    mean = np.mean([t.predict(X) for t in trees], axis=0)
    assert np.max(np.abs(pack_sklearn(trees).predict(X) - mean)) <= TOLERANCE
    extra = ExtraTreesRegressor(n_estimators=5, random_state=0).fit(X, y)
    assert np.max(np.abs(pack_sklearn(extra).predict(X) - extra.predict(X))) \
        <= TOLERANCE


def test_from_sklearn_rejects_what_it_cannot_pack():
    X, y = synthetic(100, 3, seed=6)
    with pytest.raises(ValueError, match='single-output'):
        pack_sklearn(RandomForestRegressor(3).fit(X, np.stack([y, y], axis=1)))
    with pytest.raises(ValueError, match='expected a fitted'):
        pack_sklearn('forest')
    with pytest.raises(ValueError, match='not a DecisionTreeRegressor'):
        pack_sklearn([DecisionTreeRegressor().fit(X, y), 'tree'])


def test_a_forest_set_walks_only_the_forests_asked_for(forests):
    packed = {name: pack_sklearn(model) for name, (model, _) in forests.items()}
    inputs = np.concatenate([X[5] for _, X in forests.values()])
    forest_set = ForestSet(packed)
    together = forest_set.predict_vector(inputs)
    assert np.isfinite(together).all()
    widths = [forest.n_features for forest in packed.values()]
    starts = np.cumsum([0] + widths)
    for needed in ([False, True, False, False], [True, False, True, True],
                   [False, False, False, True], [True] * 4):
        needed = np.array(needed)
        # The inputs of forests not asked for are not read: NaN there changes nothing.
        blanked = inputs.copy()
        for row in np.flatnonzero(~needed):
            blanked[starts[row]:starts[row + 1]] = np.nan
        mean, std = forest_set.predict_vector(blanked, needed)
        np.testing.assert_array_equal(mean[needed], together[0][needed])
        np.testing.assert_array_equal(std[needed], together[1][needed])
        assert np.isnan(mean[~needed]).all() and np.isnan(std[~needed]).all()
    mean, std = forest_set.predict_vector(inputs, np.zeros(4, dtype=bool))
    assert np.isnan(mean).all() and np.isnan(std).all()
    with pytest.raises(ValueError, match='forest mask'):
        forest_set.predict_vector(inputs, np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match='inputs'):
        forest_set.predict_vector(inputs[:-1])


def test_a_selection_is_built_once_and_reduces_per_forest(forests):
    packed = [pack_sklearn(model) for model, _ in forests.values()]
    evaluator = forest_eval.LevelEvaluator(packed)
    mask = np.array([True, False, True, False])
    selection = evaluator.select(mask)
    assert evaluator.select(mask.copy()) is selection
    np.testing.assert_array_equal(selection.forests, [0, 2])
    np.testing.assert_array_equal(selection.tree_counts, [packed[0].n_trees, packed[2].n_trees])
    assert len(selection.roots) == packed[0].n_trees + packed[2].n_trees
    X = forests['capped'][1][:4]
    inputs = np.concatenate([X[:, :forest.n_features] for forest in packed], axis=1)
    mean, std = evaluator.group_mean_std(evaluator.tree_values(inputs, selection), selection)
    every_mean, every_std = evaluator.group_mean_std(evaluator.tree_values(inputs))
    np.testing.assert_array_equal(mean, every_mean[:, [0, 2]])
    np.testing.assert_array_equal(std, every_std[:, [0, 2]])


def test_an_evaluator_keeps_only_its_recent_selections(forests, monkeypatch):
    monkeypatch.setattr(forest_eval, '_SELECTIONS_KEPT', 3)
    evaluator = forest_eval.LevelEvaluator([pack_sklearn(model) for model, _ in
                                            forests.values()])
    masks = [np.array([k == j for j in range(4)]) for k in range(4)]
    first = [evaluator.select(mask) for mask in masks]
    # The oldest was dropped and comes back rebuilt, equal; the most recent is kept.
    assert evaluator.select(masks[3]) is first[3]
    again = evaluator.select(masks[0])
    assert again is not first[0]
    for field in first[0]._fields:
        np.testing.assert_array_equal(getattr(again, field), getattr(first[0], field))


def test_shape_and_counts(forests):
    model, X = forests['capped']
    packed = pack_sklearn(model)
    assert packed.n_trees == 8
    assert packed.n_features == 9
    assert packed.n_nodes == sum(tree.tree_.node_count for tree in model.estimators_)
    assert packed.max_depth == max(tree.tree_.max_depth for tree in model.estimators_)
    assert packed.predict(X[0]).shape == (1,)
    assert packed.tree_predictions(X[:5]).shape == (5, 8)
    with pytest.raises(ValueError, match=r'expected \(n, 9\)'):
        packed.predict(X[:, :3])


def test_npz_round_trip_without_pickle(forests, tmp_path):
    model, X = forests['nine']
    packed = pack_sklearn(model)
    path = tmp_path / 'forest.npz'
    np.savez_compressed(path, **packed.to_arrays(prefix='d/'), note=np.array(1.0))
    with np.load(path, allow_pickle=False) as stored:
        loaded = PackedForest.from_arrays(stored, prefix='d/')
    for name in ('feature', 'threshold', 'left', 'right', 'value', 'roots'):
        assert np.array_equal(getattr(loaded, name), getattr(packed, name))
    assert (loaded.n_features, loaded.max_depth) == (packed.n_features, packed.max_depth)
    assert np.array_equal(loaded.predict(X), packed.predict(X))


@SKLEARN_OVERFLOW
def test_to_sklearn_rebuilds_an_equal_forest(forests):
    for name in ('three', 'capped'):
        model, X = forests[name]
        rebuilt = to_sklearn(pack_sklearn(model))
        probe = inputs_for(name, model, X)
        assert isinstance(rebuilt, RandomForestRegressor)
        assert np.max(np.abs(rebuilt.predict(probe) - model.predict(probe))) <= TOLERANCE
        assert [t.tree_.max_depth for t in rebuilt.estimators_] == \
            [t.tree_.max_depth for t in model.estimators_]


def test_forest_is_immutable(forests):
    model, X = forests['three']
    arrays = {name: array.copy() for name, array in
              pack_sklearn(model).to_arrays().items()}
    packed = PackedForest.from_arrays(arrays)
    before = packed.predict(X)
    arrays['value'][:] = 0.0
    assert np.array_equal(packed.predict(X), before)
    with pytest.raises(ValueError):
        packed.value[0] = 1.0
    with pytest.raises(AttributeError):
        packed.n_features = 2


def set_at(array, index, value):
    """Return a copy of ``array`` with one element replaced."""
    array = array.copy()
    array[index] = value
    return array


@pytest.fixture(scope='module')
def tiny():
    """Two trees of depth 2 as arrays, an internal node that is no root, and a leaf."""
    X, y = synthetic(200, 3, seed=9)
    model = RandomForestRegressor(n_estimators=2, max_depth=2, random_state=0).fit(X, y)
    arrays = pack_sklearn(model).to_arrays()
    is_leaf = arrays['left'] == np.arange(len(arrays['left']))
    return arrays, int(np.flatnonzero(~is_leaf)[1]), int(np.flatnonzero(is_leaf)[0])


#: kind -> (key, replacement of arrays[key] from (arrays, internal, leaf) or None to
#: delete it, expected message).
CORRUPTIONS = {
    'missing key': ('value', None, "missing array 'value'"),
    'wrong dtype': ('feature', lambda a, i, leaf: a['feature'].astype(np.int64),
                    'feature must be a int32 array'),
    'wrong shape': ('threshold', lambda a, i, leaf: a['threshold'][:, None],
                    'threshold must be 1-D'),
    'short array': ('right', lambda a, i, leaf: a['right'][:-1], 'right has'),
    'child out of range': ('left', lambda a, i, leaf: set_at(a['left'], i, 10 ** 6),
                           'out of range'),
    'negative child': ('right', lambda a, i, leaf: set_at(a['right'], i, -3), 'out of range'),
    'cycle': ('left', lambda a, i, leaf: set_at(a['left'], i, 0),
              'not greater than its parent'),
    'child in another tree': ('left', lambda a, i, leaf: set_at(a['left'], 0, a['roots'][1] + 1),
                              'outside its tree'),
    'two parents': ('right', lambda a, i, leaf: set_at(a['right'], 0, a['left'][0]),
                    'parents'),
    'half leaf': ('left', lambda a, i, leaf: set_at(a['left'], i, i), 'one child only'),
    'feature out of range': ('feature', lambda a, i, leaf: set_at(a['feature'], i, 3),
                             'feature 3 of node'),
    'negative feature': ('feature', lambda a, i, leaf: set_at(a['feature'], i, -1),
                         'feature -1 of node'),
    'leaf feature': ('feature', lambda a, i, leaf: set_at(a['feature'], leaf, 2),
                     'must have feature 0'),
    'nan threshold': ('threshold', lambda a, i, leaf: set_at(a['threshold'], i, np.nan),
                      'non-finite threshold'),
    'inf value at leaf': ('value', lambda a, i, leaf: set_at(a['value'], leaf, np.inf),
                          'non-finite value'),
    'root out of range': ('roots', lambda a, i, leaf: set_at(a['roots'], 1, 10 ** 6),
                          'roots must'),
    'first root': ('roots', lambda a, i, leaf: set_at(a['roots'], 0, 1), 'start at node 0'),
    'no trees': ('roots', lambda a, i, leaf: np.zeros(0, np.int32), 'at least one tree'),
    'tree count': ('n_trees', lambda a, i, leaf: np.array(3), 'n_trees says 3'),
    'node count': ('n_nodes', lambda a, i, leaf: np.array(4), 'n_nodes says 4'),
    'depth': ('max_depth', lambda a, i, leaf: np.array(7), 'max_depth says 7'),
    'count not an integer': ('n_features', lambda a, i, leaf: np.array(3.0),
                             'must be a 0-d integer'),
    'no features': ('n_features', lambda a, i, leaf: np.array(0), 'n_features must be'),
    'format version': ('format_version', lambda a, i, leaf: np.array(99),
                       'format version 99'),
}


def test_valid_arrays_load(tiny):
    arrays, _, _ = tiny
    assert PackedForest.from_arrays(arrays).n_trees == 2


@pytest.mark.parametrize('kind', sorted(CORRUPTIONS))
def test_corrupted_arrays_fail_at_load(tiny, kind):
    arrays, internal, leaf = tiny
    key, replacement, message = CORRUPTIONS[kind]
    broken = dict(arrays)
    if replacement is None:
        del broken[key]
    else:
        broken[key] = replacement(arrays, internal, leaf)
    with pytest.raises(ValueError, match=message):
        PackedForest.from_arrays(broken)


def test_non_finite_inputs_give_nan(forests):
    model, X = forests['three']
    packed = pack_sklearn(model)
    probe = X[:4].copy()
    probe[1, 0] = np.nan
    probe[2, 2] = np.inf
    probe[3, 1] = 1e39  # beyond float32
    mean, std = packed.predict_with_std(probe)
    assert mean[0] == pytest.approx(model.predict(X[:1])[0], abs=TOLERANCE)
    assert np.isnan(mean[1:]).all() and np.isnan(std[1:]).all()


def test_batches_larger_than_a_chunk(forests, monkeypatch):
    model, X = forests['nine']
    monkeypatch.setattr(forest_eval, '_CHUNK_ENTRIES', 100)
    packed = pack_sklearn(model)
    assert np.max(np.abs(packed.predict(X) - model.predict(X))) <= TOLERANCE


def test_forest_set_equals_each_forest(forests):
    names = ('one', 'three', 'nine', 'capped')
    packed = {name: pack_sklearn(forests[name][0]) for name in names}
    forest_set = ForestSet(packed)
    rng = np.random.default_rng(3)
    for row in range(20):
        features = {name: forests[name][1][rng.integers(len(forests[name][1]))]
                    for name in names}
        result = forest_set.predict_one(features)
        assert list(result) == list(names)
        for name in names:
            mean, std = packed[name].predict_with_std(features[name])
            assert isinstance(result[name][0], float)
            assert abs(result[name][0] - forests[name][0].predict([features[name]])[0]) \
                <= TOLERANCE
            assert abs(result[name][1] - std[0]) <= TOLERANCE
            assert abs(result[name][0] - mean[0]) <= TOLERANCE
    batch = {name: forests[name][1][:50] for name in names}
    results = forest_set.predict(batch)
    for name in names:
        mean, std = packed[name].predict_with_std(batch[name])
        assert np.max(np.abs(results[name][0] - forests[name][0].predict(batch[name]))) \
            <= TOLERANCE
        assert np.max(np.abs(results[name][1] - std)) <= TOLERANCE


def test_forest_set_isolates_a_missing_sensor(forests):
    packed = {name: pack_sklearn(forests[name][0]) for name in ('three', 'nine')}
    forest_set = ForestSet(packed)
    broken = forests['three'][1][0].copy()
    broken[1] = np.nan
    result = forest_set.predict_one({'three': broken, 'nine': forests['nine'][1][0]})
    assert np.isnan(result['three'][0]) and np.isnan(result['three'][1])
    assert result['nine'][0] == pytest.approx(
        forests['nine'][0].predict(forests['nine'][1][:1])[0], abs=TOLERANCE)


def test_forest_set_rejects_wrong_features(forests):
    packed = {name: pack_sklearn(forests[name][0]) for name in ('one', 'three')}
    forest_set = ForestSet(packed)
    with pytest.raises(ValueError, match='exactly'):
        forest_set.predict_one({'one': np.zeros(1)})
    with pytest.raises(ValueError, match='expected 3 features'):
        forest_set.predict_one({'one': np.zeros(1), 'three': np.zeros(4)})
    with pytest.raises(ValueError, match='same number of samples'):
        forest_set.predict({'one': np.zeros((2, 1)), 'three': np.zeros((3, 3))})
    with pytest.raises(ValueError, match='at least one'):
        ForestSet({})


def test_benchmark_smoke_run_reports_parity():
    """The benchmark runs (quick mode) and its parity column stays within tolerance."""
    script = Path(__file__).resolve().parents[2] / 'benchmarks' / 'forest_inference.py'
    run = subprocess.run(
        [sys.executable, str(script), '--quick', '--configs', 'shipped', '--n-jobs', '1',
         '--parity-samples', '100'],
        capture_output=True, text=True, timeout=120, check=True)
    rows = [line.split() for line in run.stdout.splitlines()
            if line.split() and line.split()[0] in STATES]
    assert [row[0] for row in rows] == list(STATES)
    assert max(float(row[-1]) for row in rows) <= TOLERANCE
    assert 'ForestSet.predict_one' in run.stdout


def test_single_leaf_trees_next_to_deep_ones(forests):
    """A depth-0 forest (constant target) evaluates alone and beside deep forests."""
    X, _ = synthetic(50, 2, seed=8)
    constant = pack_sklearn(DecisionTreeRegressor().fit(X, np.full(50, 0.25)))
    assert (constant.n_nodes, constant.max_depth) == (1, 0)
    assert np.array_equal(constant.predict(X), np.full(50, 0.25))
    model, rows = forests['nine']
    result = ForestSet({'c': constant, 'nine': pack_sklearn(model)}).predict_one(
        {'c': X[0], 'nine': rows[0]})
    assert result['c'] == (0.25, 0.0)
    assert abs(result['nine'][0] - model.predict(rows[:1])[0]) <= TOLERANCE
