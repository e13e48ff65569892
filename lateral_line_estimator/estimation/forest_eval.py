"""
The level-by-level evaluator behind every packed forest: all trees advance together.

scikit-learn's ``predict`` spends tens of milliseconds of per-call overhead on one
sample of a 500-tree forest. Here every node of every tree (of one forest, or of all
states' forests) lives in one flat record array, and all trees advance one level per
numpy step, so one sample costs a few dozen vectorised operations. It reads only the
forests' node arrays (``estimation.forest.PackedForest``), already validated.

Exactness: scikit-learn casts inputs to float32 and compares them with float64
thresholds. For a float32 ``x`` and a float64 ``t``, ``x <= t`` holds exactly when
``x <= t32``, with ``t32`` the largest float32 not above ``t``; the evaluator compares
in float32 against those rounded-down thresholds, so it takes the same branch as
scikit-learn at every node, including inputs lying exactly on a threshold.
"""

from collections import OrderedDict
from typing import NamedTuple

import numpy as np

#: Upper bound on (samples x trees) evaluated in one batch chunk, to bound memory
#: (each entry costs a few dozen bytes of temporaries per level).
_CHUNK_ENTRIES = 1 << 18

#: Every this many levels the evaluator counts the (sample, tree) pairs that sit at a
#: leaf and drops them once they are half of the pairs still moving, so deep trees do
#: not drag shallow ones through their extra levels.
_CHECK_EVERY = 3
#: Forests no deeper than this run every level without those checks: their trees end
#: at similar depths, so the counting costs more than it saves (shipped depth-10
#: bundle: 93 against 126 us per update; docs/forest.md).
_UNCHECKED_DEPTH = 16
#: Tree selections an evaluator keeps, the least recently used dropped first: a mixture
#: bundle's estimator asked for 49 distinct subsets over the three sample bags, and a
#: long formation run could ask for a few hundred (about 25 kB each).
_SELECTIONS_KEPT = 64


#: Layout of the evaluator's node record, in int32 words.
_FIRST_CHILD, _FEATURE, _THRESHOLD, _RECORD_WORDS = 0, 1, 2, 4


class TreeSelection(NamedTuple):
    """
    Some of an evaluator's forests: the trees to walk and how to reduce them per forest.

    ``forests`` (k,) the selected forests' indices, increasing; ``roots`` their trees'
    root records, forest after forest; ``tree_starts`` and ``tree_counts`` (k,) each
    forest's first position and number of trees among them; ``tree_forest`` the
    position in ``forests`` of each selected tree.
    """

    forests: np.ndarray
    roots: np.ndarray
    tree_starts: np.ndarray
    tree_counts: np.ndarray
    tree_forest: np.ndarray


class LevelEvaluator:
    """
    Several packed forests laid out as one, for joint level-by-level evaluation.

    The inputs of all forests are concatenated (forest ``g`` reads columns
    ``input_starts[g]`` onward) and so are their trees (forest ``g`` owns trees
    ``tree_starts[g]`` onward). Nodes are renumbered breadth first over all trees at
    once, so the two children of a node are adjacent (``first_child`` and
    ``first_child + 1``) and the top levels of every tree share cache lines; one
    level is then ``node = first_child[node] + (x[feature[node]] > threshold[node])``.

    The three per-node fields sit in one 16-byte record (int32 first child, int32
    feature, float32 threshold, padding), because one gather of raw 16-byte items is
    cheaper than three gathers of 4-byte ones; measured in docs/forest.md.
    """

    def __init__(self, forests):
        self.n_forests = len(forests)
        self.input_starts = np.cumsum([0] + [f.n_features for f in forests])[:-1]
        self.tree_starts = np.cumsum([0] + [f.n_trees for f in forests])[:-1]
        self.n_inputs = sum(f.n_features for f in forests)
        self.n_trees = sum(f.n_trees for f in forests)
        self.tree_counts = np.array([f.n_trees for f in forests])
        self.depth = max(f.max_depth for f in forests)
        self.check_every = _CHECK_EVERY if self.depth > _UNCHECKED_DEPTH else self.depth + 1
        node_starts = np.cumsum([0] + [f.n_nodes for f in forests])[:-1]
        left = np.concatenate([f.left + s for f, s in zip(forests, node_starts)])
        right = np.concatenate([f.right + s for f, s in zip(forests, node_starts)])
        feature = np.concatenate([f.feature + s for f, s in zip(forests, self.input_starts)])
        threshold = np.concatenate([f.threshold for f in forests])
        roots = np.concatenate([f.roots + s for f, s in zip(forests, node_starts)])
        value = np.concatenate([f.value for f in forests])

        # Breadth-first renumbering: order[k] is the old index of new node k.
        order, frontier = [roots], roots
        while frontier.size:
            frontier = frontier[left[frontier] != frontier]
            frontier = np.stack([left[frontier], right[frontier]], axis=1).ravel()
            order.append(frontier)
        order = np.concatenate(order)
        renumber = np.empty(len(order), dtype=np.int64)
        renumber[order] = np.arange(len(order))
        is_leaf = left[order] == order
        words = np.zeros((len(order), _RECORD_WORDS), dtype=np.int32)
        words[:, _FIRST_CHILD] = np.where(is_leaf, np.arange(len(order)), renumber[left[order]])
        words[:, _FEATURE] = feature[order]
        # A leaf's +inf threshold makes the comparison False for every finite input,
        # so the node stays put at first_child, which is itself.
        words[:, _THRESHOLD] = np.where(is_leaf, np.float32(np.inf),
                                        _float32_at_most(threshold[order])).view(np.int32)
        self.records = words.view(f'V{words.itemsize * _RECORD_WORDS}').ravel()
        self.value = value[order]
        # Breadth first, tree t's root is record t.
        self.roots = np.arange(len(roots), dtype=np.int32)
        self._selections = OrderedDict()
        self.every_forest = self.select(np.ones(self.n_forests, dtype=bool))

    def select(self, forests):
        """
        Return the :class:`TreeSelection` of the forests where the mask ``forests`` is True.

        The last :data:`_SELECTIONS_KEPT` are kept: a caller asks for the same few
        again and again.
        """
        forests = np.asarray(forests, dtype=bool)
        if forests.shape != (self.n_forests,):
            raise ValueError(f'expected a ({self.n_forests},) forest mask, got shape '
                             f'{forests.shape}')
        key = forests.tobytes()
        if key in self._selections:
            self._selections.move_to_end(key)
        else:
            chosen = np.flatnonzero(forests)
            counts = self.tree_counts[chosen]
            self._selections[key] = TreeSelection(
                forests=chosen,
                roots=self.roots[np.repeat(forests, self.tree_counts)],
                tree_starts=np.cumsum(np.concatenate([[0], counts]))[:-1],
                tree_counts=counts,
                tree_forest=np.repeat(np.arange(len(chosen)), counts))
            if len(self._selections) > _SELECTIONS_KEPT:
                self._selections.popitem(last=False)
        return self._selections[key]

    def tree_values(self, inputs, selection=None):
        """
        Return each selected tree's prediction for each row of ``inputs``.

        ``inputs`` is (n, n_inputs), every forest's columns (those of forests not
        selected are not read); it is cast to float32 as scikit-learn does.
        ``selection`` (:meth:`select`; None: every forest) gives the trees walked, so the
        result is (n, trees selected). Trees of a forest with any non-finite input in a
        row give NaN in that row.
        """
        selection = self.every_forest if selection is None else selection
        with np.errstate(over='ignore'):
            inputs = np.asarray(inputs, dtype=np.float32)
        finite = np.isfinite(inputs)
        all_finite = finite.all()
        if not all_finite:
            inputs = np.where(finite, inputs, np.float32(0.0))
        rows, roots = len(inputs), selection.roots
        values = np.empty((rows, len(roots)))
        chunk = max(1, _CHUNK_ENTRIES // max(len(roots), 1))
        for start in range(0, rows, chunk):
            block = inputs[start:start + chunk]
            leaves = self._leaves(block.ravel(), len(block), roots)
            values[start:start + chunk] = self.value[leaves].reshape(len(block), -1)
        if not all_finite:
            forest_ok = np.logical_and.reduceat(finite, self.input_starts,
                                                axis=1)[:, selection.forests]
            values[~forest_ok[:, selection.tree_forest]] = np.nan
        return values

    def _leaves(self, inputs, rows, roots):
        """Return the leaf reached by every (row, tree) pair, row-major, as node indices."""
        node = np.tile(roots, rows)
        # Offset of each pair's row in the flat inputs; a lone row needs none.
        row_base = (np.repeat(np.arange(rows, dtype=np.int32) * self.n_inputs, len(roots))
                    if rows > 1 else None)
        leaves, active = None, None
        for level in range(1, self.depth + 1):
            words = self.records.take(node).view(np.int32)
            column = words[_FEATURE::_RECORD_WORDS]
            if row_base is not None:
                column = column + row_base
            threshold = words[_THRESHOLD::_RECORD_WORDS].view(np.float32)
            step = words[_FIRST_CHILD::_RECORD_WORDS] + (inputs.take(column) > threshold)
            if level % self.check_every == 0 and level < self.depth:
                settled = step == node
                n_settled = np.count_nonzero(settled)
                # Compacting costs a few operations; it pays once it halves the work.
                if 2 * n_settled >= len(step):
                    if active is None:
                        leaves, active = np.empty_like(step), np.arange(len(step))
                    leaves[active[settled]] = step[settled]
                    moving = ~settled
                    active, step = active[moving], step[moving]
                    if row_base is not None:
                        row_base = row_base[moving]
                    if step.size == 0:
                        return leaves
            node = step
        if active is None:
            return node
        leaves[active] = node
        return leaves

    def group_mean_std(self, values, selection=None):
        """
        Return per selected forest (mean, std) of tree predictions, each (n, k).

        ``values`` is (n, trees selected) from :meth:`tree_values` with the same
        ``selection`` (None: every forest); std is the population standard deviation
        over the forest's trees.
        """
        selection = self.every_forest if selection is None else selection
        mean = np.add.reduceat(values, selection.tree_starts, axis=1) / selection.tree_counts
        deviation = values - mean[:, selection.tree_forest]
        variance = np.add.reduceat(deviation * deviation, selection.tree_starts, axis=1)
        return mean, np.sqrt(variance / selection.tree_counts)


def _float32_at_most(threshold):
    """Return the largest float32 not above each float64 ``threshold``."""
    with np.errstate(over='ignore'):
        rounded = threshold.astype(np.float32)
    above = rounded.astype(np.float64) > threshold
    rounded[above] = np.nextafter(rounded[above], np.float32(-np.inf))
    return rounded
