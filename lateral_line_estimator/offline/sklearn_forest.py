"""
Conversions between scikit-learn forests and the packed format (training time only).

Training packs every fitted forest with :func:`pack_sklearn` before it is written to a
bundle; :func:`to_sklearn` rebuilds scikit-learn's forest from the arrays, for the
bench and the parity tests. The robot never imports this module.
"""

from lateral_line_estimator.estimation.forest import NODE_ARRAYS, PackedForest, tree_depth
import numpy as np
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor
from sklearn.tree import DecisionTreeRegressor
from sklearn.tree._tree import NODE_DTYPE, Tree
from sklearn.utils.validation import check_is_fitted


def pack_sklearn(model):
    """
    Return a fitted regressor as a :class:`PackedForest`.

    ``model`` is a fitted ``RandomForestRegressor`` or ``ExtraTreesRegressor`` with
    one output, a fitted ``DecisionTreeRegressor``, or a sequence of fitted trees
    (predicted as their mean).
    """
    if isinstance(model, (RandomForestRegressor, ExtraTreesRegressor)):
        check_is_fitted(model)
        trees = list(model.estimators_)
    elif isinstance(model, DecisionTreeRegressor):
        trees = [model]
    elif isinstance(model, (list, tuple)) and model:
        trees = list(model)
    else:
        raise ValueError('expected a fitted RandomForestRegressor, ExtraTreesRegressor, '
                         f'DecisionTreeRegressor or a list of trees, got {model!r}')
    for tree in trees:
        if not isinstance(tree, DecisionTreeRegressor):
            raise ValueError(f'not a DecisionTreeRegressor: {tree!r}')
        check_is_fitted(tree)
        if tree.n_outputs_ != 1:
            raise ValueError(f'only single-output forests pack, got {tree.n_outputs_}')
    n_features = {tree.n_features_in_ for tree in trees}
    if len(n_features) != 1:
        raise ValueError(f'trees disagree on the number of features: {n_features}')
    parts = {name: [] for name in (*NODE_ARRAYS, 'roots')}
    start = 0
    for tree in trees:
        nodes = tree.tree_
        local = np.arange(nodes.node_count)
        is_leaf = nodes.children_left < 0
        parts['left'].append(np.where(is_leaf, local, nodes.children_left) + start)
        parts['right'].append(np.where(is_leaf, local, nodes.children_right) + start)
        parts['feature'].append(np.where(is_leaf, 0, nodes.feature))
        parts['threshold'].append(np.where(is_leaf, 0.0, nodes.threshold))
        parts['value'].append(nodes.value[:, 0, 0])
        parts['roots'].append([start])
        start += nodes.node_count
    packed = {name: np.concatenate(chunks).astype(np.int32 if name == 'roots'
                                                  else NODE_ARRAYS[name])
              for name, chunks in parts.items()}
    return PackedForest(**packed, n_features=n_features.pop())


def to_sklearn(forest):
    """
    Return a fitted ``RandomForestRegressor`` equal to a :class:`PackedForest`.

    Each tree's internal state is set in memory from the packed nodes (impurities
    and sample counts, which prediction does not use, are zero). For benchmarks
    and parity checks.
    """
    model = RandomForestRegressor(n_estimators=forest.n_trees)
    model.estimator_ = DecisionTreeRegressor()
    model.estimators_ = []
    ends = np.append(forest.roots[1:], forest.n_nodes)
    for start, end in zip(forest.roots, ends):
        span = slice(start, end)
        local = np.arange(end - start)
        is_leaf = forest.left[span] == local + start
        nodes = np.zeros(end - start, dtype=NODE_DTYPE)
        nodes['left_child'] = np.where(is_leaf, -1, forest.left[span] - start)
        nodes['right_child'] = np.where(is_leaf, -1, forest.right[span] - start)
        nodes['feature'] = np.where(is_leaf, -2, forest.feature[span])
        nodes['threshold'] = np.where(is_leaf, -2.0, forest.threshold[span])
        tree_state = Tree(forest.n_features, np.ones(1, dtype=np.intp), 1)
        # Tree has no public constructor from node arrays; __setstate__ is what
        # unpickling calls, here fed from memory.
        tree_state.__setstate__({
            'max_depth': tree_depth(forest.left[span] - start, forest.right[span] - start,
                                    np.zeros(1, dtype=np.int64)),
            'node_count': end - start,
            'nodes': nodes,
            'values': forest.value[span].reshape(-1, 1, 1).copy(),
        })
        tree = DecisionTreeRegressor()
        tree.tree_ = tree_state
        tree.n_features_in_ = forest.n_features
        tree.n_outputs_ = 1
        model.estimators_.append(tree)
    model.n_features_in_ = forest.n_features
    model.n_outputs_ = 1
    return model
