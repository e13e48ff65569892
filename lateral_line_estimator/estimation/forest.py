"""
Random-forest regressors as packed numpy arrays: the format, its checks, prediction.

This is what the robot loads (``estimation.bundle``) and runs. The level-by-level
evaluator lives in ``estimation.forest_eval``; packing a fitted scikit-learn forest is
a training-time step (``offline.sklearn_forest``), so the robot's path never imports
scikit-learn.

The packed format (what :meth:`PackedForest.to_arrays` writes and
:meth:`PackedForest.from_arrays` validates) is per node, indices global in the forest:

- ``feature`` int32: the input column an internal node splits on; 0 at leaves, so a
  gather never leaves the input vector.
- ``threshold`` float64: an internal node sends ``x`` left when ``x <= threshold``
  (ignored at leaves; written as 0).
- ``left``, ``right`` int32: the children, both greater than the node itself (so
  there are no cycles); a leaf points to itself in both, so extra levels are no-ops.
- ``value`` float64: the node's prediction in the target's SI unit (used at leaves).
- ``roots`` int32: each tree's root. Trees are stored one after the other: tree ``t``
  owns the nodes ``roots[t]`` up to ``roots[t + 1]`` (or the end), root first.
- 0-d integers ``format_version``, ``n_features``, ``n_trees``, ``n_nodes``,
  ``max_depth`` (edges on the longest root-to-leaf path; a lone root has depth 0).

Predictions take the same branch as scikit-learn at every node (see
``estimation.forest_eval``). Non-finite inputs (NaN, inf, or finite values beyond the
float32 range) mean a missing or broken sensor: the forest fed by them returns NaN for
that sample rather than a number scikit-learn would have routed through its trees
arbitrarily.
"""

from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

from lateral_line_estimator.estimation.forest_eval import LevelEvaluator
import numpy as np

#: Version of the packed array format written by :meth:`PackedForest.to_arrays`.
FORMAT_VERSION = 1

#: Names of the node arrays of the packed format and their dtypes.
NODE_ARRAYS = {
    'feature': np.dtype(np.int32),
    'threshold': np.dtype(np.float64),
    'left': np.dtype(np.int32),
    'right': np.dtype(np.int32),
    'value': np.dtype(np.float64),
}

#: Names of the 0-d integer entries of the packed format.
COUNTS = ('format_version', 'n_features', 'n_trees', 'n_nodes', 'max_depth')


def _fail(message):
    raise ValueError(f'packed forest: {message}')


def _first_bad(mask):
    """Return the index of the first True in ``mask``."""
    return int(np.flatnonzero(mask)[0])


def tree_depth(left, right, roots):
    """
    Return the longest root-to-leaf path (in edges) over all trees.

    Assumes a validated forest: children greater than their parents, leaves pointing
    to themselves, every non-root node with exactly one parent.
    """
    depth = 0
    frontier = roots
    while True:
        frontier = frontier[left[frontier] != frontier]
        if frontier.size == 0:
            return depth
        frontier = np.concatenate([left[frontier], right[frontier]])
        depth += 1


@dataclass(frozen=True, eq=False)
class PackedForest:
    """
    A fitted single-output regression forest as flat, read-only node arrays.

    See the module docstring for the format. Construction validates everything and
    raises ``ValueError`` on any inconsistency, so a corrupted model fails at load.
    Predictions are the mean of the trees' leaf values, in the target's SI unit.
    """

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    value: np.ndarray
    roots: np.ndarray
    n_features: int
    max_depth: int = field(init=False)

    def __post_init__(self):
        arrays = {name: getattr(self, name) for name in (*NODE_ARRAYS, 'roots')}
        for name, array in arrays.items():
            expected = np.dtype(np.int32) if name == 'roots' else NODE_ARRAYS[name]
            if not isinstance(array, np.ndarray) or array.dtype != expected:
                got = getattr(array, 'dtype', type(array).__name__)
                _fail(f'{name} must be a {expected} array, got {got}')
            if array.ndim != 1:
                _fail(f'{name} must be 1-D, got shape {array.shape}')
            # A private read-only copy: nobody can change a validated forest.
            frozen = array.copy()
            frozen.flags.writeable = False
            object.__setattr__(self, name, frozen)
        if isinstance(self.n_features, bool) or not isinstance(self.n_features,
                                                               (int, np.integer)):
            _fail(f'n_features must be an integer, got {self.n_features!r}')
        object.__setattr__(self, 'n_features', int(self.n_features))
        object.__setattr__(self, 'max_depth', self._validate())

    def _validate(self):
        """Check the node arrays; return the forest's depth."""
        n_nodes = len(self.feature)
        for name in ('threshold', 'left', 'right', 'value'):
            if len(getattr(self, name)) != n_nodes:
                _fail(f'{name} has {len(getattr(self, name))} entries, feature has {n_nodes}')
        if n_nodes == 0 or len(self.roots) == 0:
            _fail('a forest needs at least one tree and one node')
        if self.n_features < 1:
            _fail(f'n_features must be at least 1, got {self.n_features}')
        roots = self.roots
        if roots[0] != 0:
            _fail(f'the first tree must start at node 0, roots[0] is {roots[0]}')
        if np.any(np.diff(roots) <= 0) or roots[-1] >= n_nodes:
            _fail(f'roots must increase strictly and stay below n_nodes={n_nodes}')
        node = np.arange(n_nodes, dtype=np.int32)
        tree_end = np.repeat(np.append(roots[1:], n_nodes), np.diff(roots, append=n_nodes))
        left, right = self.left, self.right
        is_leaf = (left == node) & (right == node)
        internal = ~is_leaf
        half = internal & ((left == node) | (right == node))
        if half.any():
            _fail(f'node {_first_bad(half)} points to itself through one child only')
        for name, child in (('left', left), ('right', right)):
            outside = internal & ((child < 0) | (child >= n_nodes))
            if outside.any():
                i = _first_bad(outside)
                _fail(f'{name} child {child[i]} of node {i} out of range [0, {n_nodes})')
            backward = internal & (child <= node)
            if backward.any():
                i = _first_bad(backward)
                _fail(f'{name} child {child[i]} of node {i} is not greater than its parent')
            foreign = internal & (child >= tree_end)
            if foreign.any():
                i = _first_bad(foreign)
                _fail(f'{name} child {child[i]} of node {i} lies outside its tree')
        parents = np.bincount(np.concatenate([left[internal], right[internal]]),
                              minlength=n_nodes)
        expected = np.ones(n_nodes, dtype=parents.dtype)
        expected[roots] = 0
        wrong = parents != expected
        if wrong.any():
            i = _first_bad(wrong)
            _fail(f'node {i} has {parents[i]} parents, a {"root" if expected[i] == 0 else "node"}'
                  f' has {expected[i]}')
        feature = self.feature
        bad = internal & ((feature < 0) | (feature >= self.n_features))
        if bad.any():
            i = _first_bad(bad)
            _fail(f'feature {feature[i]} of node {i} out of range [0, {self.n_features})')
        bad = is_leaf & (feature != 0)
        if bad.any():
            _fail(f'leaf {_first_bad(bad)} must have feature 0, has {feature[_first_bad(bad)]}')
        bad = internal & ~np.isfinite(self.threshold)
        if bad.any():
            _fail(f'internal node {_first_bad(bad)} has a non-finite threshold')
        bad = is_leaf & ~np.isfinite(self.value)
        if bad.any():
            _fail(f'leaf {_first_bad(bad)} has a non-finite value')
        return tree_depth(left, right, roots)

    def __repr__(self):
        return (f'PackedForest(n_trees={self.n_trees}, n_nodes={self.n_nodes}, '
                f'n_features={self.n_features}, max_depth={self.max_depth})')

    @property
    def n_trees(self):
        """Return the number of trees."""
        return len(self.roots)

    @property
    def n_nodes(self):
        """Return the number of nodes over all trees."""
        return len(self.feature)

    @property
    def nbytes(self):
        """Return the size of the packed node arrays in bytes."""
        return sum(getattr(self, name).nbytes for name in (*NODE_ARRAYS, 'roots'))

    def to_arrays(self, prefix=''):
        """
        Return the packed format as plain numeric arrays, keys ``prefix + name``.

        Suitable for ``np.savez_compressed`` and ``np.load(path, allow_pickle=False)``;
        a prefix lets one file hold several forests.
        """
        arrays = {name: getattr(self, name) for name in (*NODE_ARRAYS, 'roots')}
        counts = {'format_version': FORMAT_VERSION, 'n_features': self.n_features,
                  'n_trees': self.n_trees, 'n_nodes': self.n_nodes, 'max_depth': self.max_depth}
        arrays.update({name: np.array(count, dtype=np.int64) for name, count in counts.items()})
        return {prefix + name: array for name, array in arrays.items()}

    @classmethod
    def from_arrays(cls, arrays, prefix=''):
        """
        Rebuild a forest from :meth:`to_arrays` output (or a loaded ``.npz``).

        Keys not starting with ``prefix`` are ignored. Raises ``ValueError`` naming
        the first problem: a missing key, a wrong dtype or shape, an unsupported format
        version, counts that disagree with the arrays, or any invalid node.
        """
        def entry(name):
            key = prefix + name
            if key not in arrays:
                _fail(f'missing array {key!r}')
            return np.asarray(arrays[key])

        counts = {}
        for name in COUNTS:
            count = entry(name)
            if count.shape != () or count.dtype.kind not in 'iu':
                _fail(f'{prefix + name} must be a 0-d integer, got {count.dtype} {count.shape}')
            counts[name] = int(count)
        if counts['format_version'] != FORMAT_VERSION:
            _fail(f'format version {counts["format_version"]} is not {FORMAT_VERSION}')
        forest = cls(**{name: entry(name) for name in (*NODE_ARRAYS, 'roots')},
                     n_features=counts['n_features'])
        for name in ('n_trees', 'n_nodes', 'max_depth'):
            if counts[name] != getattr(forest, name):
                _fail(f'{prefix + name} says {counts[name]}, the arrays say '
                      f'{getattr(forest, name)}')
        return forest

    # -- prediction ----------------------------------------------------------------

    @cached_property
    def _evaluator(self):
        return LevelEvaluator([self])

    def _rows(self, X):
        """Return X as a 2-D array with one sample a row, checking its width."""
        X = np.asarray(X)
        if X.ndim == 1:
            X = X[np.newaxis]
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(f'expected (n, {self.n_features}) or ({self.n_features},) '
                             f'inputs, got shape {np.shape(X)}')
        return X

    def tree_predictions(self, X):
        """Return each tree's prediction, (n, n_trees); NaN rows for non-finite inputs."""
        return self._evaluator.tree_values(self._rows(X))

    def predict(self, X):
        """Return the forest's prediction (mean over trees), (n,); X is (n, k) or (k,)."""
        return self.predict_with_std(X)[0]

    def predict_with_std(self, X):
        """Return (mean, std), each (n,): std is the population spread over the trees."""
        mean, std = self._evaluator.group_mean_std(self.tree_predictions(X))
        return mean[:, 0], std[:, 0]


class ForestSet:
    """
    Several named forests (one per state) evaluated together in one level loop.

    Everything is laid out at construction; a call fills one input vector, runs the
    level loop over the trees of the forests asked for (all, unless ``needed`` says
    otherwise) and reduces per forest. This is what the estimator runs at every frame:
    a mixture bundle's gates and the experts answering, in one loop, each forest's
    nodes held once.
    """

    def __init__(self, forests: Mapping[str, PackedForest]):
        if not forests:
            raise ValueError('a ForestSet needs at least one forest')
        for name, forest in forests.items():
            if not isinstance(forest, PackedForest):
                raise ValueError(f'forest {name!r} is not a PackedForest: {forest!r}')
        self.names = tuple(forests)
        self.forests = dict(forests)
        self._evaluator = LevelEvaluator([forests[name] for name in self.names])
        self._slices = {
            name: slice(start, start + forests[name].n_features)
            for name, start in zip(self.names, self._evaluator.input_starts)}

    def _check_names(self, features):
        if features.keys() != self._slices.keys():
            raise ValueError(f'features must be given for exactly {list(self.names)}, '
                             f'got {list(features)}')

    def predict_one(self, features: Mapping[str, np.ndarray]):
        """
        Predict one sample for every forest.

        ``features[name]`` is that forest's 1-D input vector (its sensors' HPVs in Pa,
        in the order it was trained on). Return ``{name: (mean, std)}`` as floats in
        the state's SI unit; NaN for a forest given a non-finite input.
        """
        self._check_names(features)
        inputs = np.empty(self._evaluator.n_inputs)
        for name, columns in self._slices.items():
            vector = np.asarray(features[name])
            if vector.shape != (columns.stop - columns.start,):
                raise ValueError(f'{name}: expected {columns.stop - columns.start} '
                                 f'features, got shape {vector.shape}')
            inputs[columns] = vector
        mean, std = self.predict_vector(inputs)
        return {name: (float(mean[g]), float(std[g])) for g, name in enumerate(self.names)}

    def predict_vector(self, inputs, needed=None):
        """
        Predict one sample from all forests' features laid end to end.

        ``inputs`` is (n_inputs,): each forest's input vector in :attr:`names` order (what
        the estimator assembles anyway). ``needed`` (n_forests,) bool selects the forests
        to walk (None: all), in one level loop; the others' entries are NaN and their
        inputs are not read. Return (mean (n_forests,), std (n_forests,)) in the states'
        SI units; NaN for a forest given a non-finite input.
        """
        if np.shape(inputs) != (self._evaluator.n_inputs,):
            raise ValueError(f'expected ({self._evaluator.n_inputs},) inputs, got shape '
                             f'{np.shape(inputs)}')
        selection = (self._evaluator.every_forest if needed is None
                     else self._evaluator.select(needed))
        mean, std = np.full(len(self.names), np.nan), np.full(len(self.names), np.nan)
        if len(selection.forests):
            values = self._evaluator.tree_values(np.asarray(inputs)[np.newaxis], selection)
            chosen_mean, chosen_std = self._evaluator.group_mean_std(values, selection)
            mean[selection.forests], std[selection.forests] = chosen_mean[0], chosen_std[0]
        return mean, std

    def predict(self, features: Mapping[str, np.ndarray]):
        """
        Predict a batch: ``features[name]`` is (n, k_name); all forests share n.

        Return ``{name: (mean (n,), std (n,))}``.
        """
        self._check_names(features)
        blocks = [self.forests[name]._rows(features[name]) for name in self.names]
        if len({len(block) for block in blocks}) != 1:
            raise ValueError('every forest needs the same number of samples, got '
                             f'{[len(block) for block in blocks]}')
        with np.errstate(over='ignore'):
            inputs = np.concatenate([block.astype(np.float32) for block in blocks], axis=1)
        mean, std = self._evaluator.group_mean_std(self._evaluator.tree_values(inputs))
        return {name: (mean[:, g], std[:, g]) for g, name in enumerate(self.names)}
