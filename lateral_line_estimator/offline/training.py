"""
Training of the per-state random forests, and the bundle the robot loads.

Each state's forest is trained on its experiment's smoothed HPVs through the same
feature code the estimator runs (:mod:`lateral_line_estimator.estimation.features`), on the state's
ranked M_r sensors. Metrics are recorded both the study's way (in-sample) and ours
(grouped cross-validation: whole recordings held out), in the state's SI unit. The
held-out predictions also calibrate each state's published std (``offline.uncertainty``).
"""

from dataclasses import asdict, dataclass, replace
from pathlib import Path

from lateral_line_estimator.estimation.bundle import StateModel
from lateral_line_estimator.estimation.uncertainty import UNCALIBRATED
from lateral_line_estimator.layout import STATE_SPECS
from lateral_line_estimator.offline.metrics import regression_metrics
from lateral_line_estimator.offline.parallel import workers
from lateral_line_estimator.offline.samples import (dataset_features, dataset_rate_hz,
                                                    recording_folds, recording_groups,
                                                    state_values)
from lateral_line_estimator.offline.sklearn_forest import pack_sklearn
from lateral_line_estimator.offline.uncertainty import fit_std_calibration
import numpy as np
from sklearn.ensemble import RandomForestRegressor
from sklearn.model_selection import cross_val_predict, GroupKFold


#: Forest algorithms :class:`ForestSettings` may name.
ALGORITHMS = ('random_forest', 'extra_trees')


@dataclass(frozen=True)
class ForestSettings:
    """
    How one state's forest is grown: algorithm, split features and size limits.

    The defaults are the study's (METHOD.md): a random forest (bootstrap samples, the
    best split) choosing among max(1, floor(k/3)) features per split (``max_features``
    None), fully grown. ``extra_trees`` grows extremely randomised trees instead (all
    rows, random split thresholds), which averages to a smoother function of the
    features; ``max_features`` a fraction (0, 1] of the k features. Size limits use
    scikit-learn's names (None = unlimited): the robot's bundle has a size budget, and
    :mod:`lateral_line_estimator.offline.size_study` measures what limits cost in accuracy.
    """

    n_estimators: int = 100
    max_leaf_nodes: int = None
    max_depth: int = None
    min_samples_leaf: int = 1
    algorithm: str = 'random_forest'
    max_features: float = None

    def __post_init__(self):
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f'algorithm must be one of {list(ALGORITHMS)}, '
                             f'got {self.algorithm!r}')
        if self.max_features is not None and not 0 < self.max_features <= 1:
            raise ValueError(f'max_features must be a fraction in (0, 1] or None (the '
                             f"study's floor(k/3)), got {self.max_features!r}")

    def split_features(self, n_features):
        """Return the number of features each split chooses among."""
        if self.max_features is None:
            return max(1, n_features // 3)
        return max(1, int(round(self.max_features * n_features)))

    @property
    def bootstrap(self):
        """Return True if each tree is grown on a bootstrap sample (random forests)."""
        return self.algorithm == 'random_forest'

    def to_dict(self):
        """Plain dict for the manifest."""
        return asdict(self)


def make_forest(n_features, settings=ForestSettings(), random_state=0, n_jobs=1):
    """Return an unfitted forest of ``settings`` for ``n_features`` features."""
    from sklearn.ensemble import ExtraTreesRegressor
    forest_class = (RandomForestRegressor if settings.algorithm == 'random_forest'
                    else ExtraTreesRegressor)
    return forest_class(
        n_estimators=settings.n_estimators, max_leaf_nodes=settings.max_leaf_nodes,
        max_depth=settings.max_depth, min_samples_leaf=settings.min_samples_leaf,
        max_features=settings.split_features(n_features), bootstrap=settings.bootstrap,
        random_state=random_state, n_jobs=n_jobs)


def grouped_cv_predict(model, X, y, groups, n_splits=5):
    """
    Return out-of-fold predictions (n,) of ``model``, holding out whole groups.

    ``groups`` (n,) labels the samples that must stay together (a recording); the folds
    are sklearn's ``GroupKFold(n_splits)``, so groups labelled 0..n_splits-1 (as from
    ``samples.recording_folds``) are held out one label per fold.
    """
    return cross_val_predict(model, X, y, groups=groups, cv=GroupKFold(n_splits))


def training_rows(dataset, state, spec, n_splits=5):
    """
    Return the complete feature rows (n, k), their state values (n,) and CV folds (n,).

    ``n_splits`` 0 gives no folds (None).
    """
    features = dataset_features(dataset, spec, dataset_rate_hz(dataset))
    keep = np.isfinite(features).all(axis=1)
    folds = recording_folds(dataset, state, n_splits)[keep] if n_splits else None
    return features[keep], state_values(dataset, state)[keep], folds


def _fit_task(n_features, settings, random_state, features, values, folds, held_out):
    """
    Fit one forest on the rows outside fold ``held_out``, or on all rows if it is None.

    Returns the fitted forest (all rows), or its predictions (SI) of the held-out rows
    with the spread of its trees around them (the std the calibration starts from).
    """
    train = np.ones(len(values), dtype=bool) if held_out is None else folds != held_out
    forest = make_forest(n_features, settings, random_state).fit(features[train],
                                                                 values[train])
    if held_out is None:
        return forest
    trees = np.array([tree.predict(features[~train]) for tree in forest.estimators_])
    return trees.mean(axis=0), trees.std(axis=0)


def train_state_models(dataset, state, candidates, settings=ForestSettings(), random_state=0,
                       n_jobs=1, cv_splits=5, dataset_name='', cluster=None):
    """
    Train one state's forest on each ``(FeatureSpec, selection)`` candidate.

    Returns their :class:`StateModel` in candidate order. Every fit (each candidate on
    all rows, and on all rows but one fold of the grouped cross-validation) is one task
    of ``offline.parallel.workers``: ``n_jobs`` local processes or ``cluster``, with the
    same forests either way. See :func:`train_state_model` for the other arguments.
    """
    rows = []
    for spec, _ in candidates:
        features, values, folds = training_rows(dataset, state, spec, cv_splits)
        if len(values) == 0:
            raise ValueError(f'no complete feature rows for {state} in '
                             f'{dataset_name or "dataset"}')
        held_out = np.unique(folds) if cv_splits else ()
        if cv_splits and len(held_out) != cv_splits:
            raise ValueError(f'{state} in {dataset_name or "dataset"}: {cv_splits}-fold '
                             f'grouped cross-validation needs {cv_splits} recordings (of '
                             f'each value in a study file), found {len(held_out)} folds')
        rows.append((features, values, folds, held_out))
    calls = [(_fit_task, (spec.n_features, settings, random_state, features, values, folds,
                          fold))
             for (spec, _), (features, values, folds, held_out) in zip(candidates, rows)
             for fold in (None, *held_out)]
    shared = [array for features, values, folds, _ in rows
              for array in (features, values, folds) if array is not None]
    with workers(n_jobs, cluster, shared) as pool:
        fits = iter(pool.run(calls))
    return [_state_model(dataset, state, spec, settings, random_state, selection,
                         dataset_name, features, values, folds, held_out, fits)
            for (spec, selection), (features, values, folds, held_out)
            in zip(candidates, rows)]


def _state_model(dataset, state, spec, settings, random_state, selection, dataset_name,
                 features, values, folds, held_out, fits):
    """Return the :class:`StateModel` of one candidate from its fits (taken from ``fits``)."""
    forest = next(fits)
    per_value = dataset.swept
    metrics = {'in_sample': regression_metrics(values, forest.predict(features), per_value)}
    uncertainty, uncertainty_fit = UNCALIBRATED, {'method': 'none: trained without '
                                                            'cross-validation'}
    if len(held_out):
        predicted, tree_std = np.empty(len(values)), np.empty(len(values))
        for fold in held_out:
            predicted[folds == fold], tree_std[folds == fold] = next(fits)
        uncertainty, uncertainty_fit = fit_std_calibration(predicted - values, tree_std)
        metrics['grouped_cv'] = {
            **regression_metrics(values, predicted, per_value, uncertainty.apply(tree_std)),
            'n_splits': len(held_out)}
    state_spec = STATE_SPECS[state]
    return StateModel(
        state=state, unit=state_spec.unit, description=state_spec.description,
        features=spec, forest=pack_sklearn(forest),
        feature_min=features.min(axis=0), feature_max=features.max(axis=0),
        state_min=float(values.min()), state_max=float(values.max()), metrics=metrics,
        hyperparameters={**settings.to_dict(),
                         'split_features': settings.split_features(spec.n_features),
                         'bootstrap': settings.bootstrap, 'random_state': random_state},
        selection=dict(selection or {}),
        dataset={'file': dataset_name, 'rows': int(len(values)),
                 'recordings': int(len(np.unique(recording_groups(dataset))))},
        uncertainty=uncertainty, uncertainty_fit=uncertainty_fit)


def train_state_model(dataset, state, spec, settings=ForestSettings(), random_state=0,
                      n_jobs=1, cv_splits=5, selection=None, dataset_name='', cluster=None):
    """
    Train one state's forest and return its :class:`StateModel`.

    ``dataset`` is a study experiment file or a joint file (``datasets.read_dataset``);
    ``spec`` the :class:`FeatureSpec`; ``settings`` the forest's :class:`ForestSettings`;
    ``cv_splits`` the folds of the grouped cross-validation (0 skips it, for quick
    tests); ``selection`` how the sensors were chosen (recorded in the manifest);
    ``n_jobs`` the local processes that fit the forests, or ``cluster`` (an
    ``offline.cluster.Cluster``) the Dask workers.
    """
    return train_state_models(dataset, state, [(spec, selection)], settings, random_state,
                              n_jobs, cv_splits, dataset_name, cluster)[0]


#: A candidate this close to the best grouped-CV R^2 counts as good as the best: the
#: simplest such one wins, since a smaller gain does not pay for a longer warm-up or a
#: dependency on the IMU.
CHOICE_TOLERANCE_R2 = 0.001
#: How :func:`best_state_model` chooses among candidates (recorded in the manifest).
FEATURE_SET_RULE = (f'the first candidate (in the order sample, window, window+imu, pooled; '
                    f'shorter windows first) within {CHOICE_TOLERANCE_R2} of the highest '
                    'grouped-CV R^2 (whole recordings held out)')


def best_state_model(dataset, state, candidates, settings=ForestSettings(), random_state=0,
                     n_jobs=1, cv_splits=5, dataset_name='', report=None, cluster=None):
    """
    Train one state on each candidate feature spec; return the chosen :class:`StateModel`.

    ``candidates`` are ``(FeatureSpec, selection record)`` pairs, simplest first; they
    may differ in feature set, sensors and window length. With one candidate it is
    simply trained; with several, each is trained with grouped cross-validation and the
    first within :data:`CHOICE_TOLERANCE_R2` of the best grouped-CV R^2 wins. Its
    ``selection`` then holds ``feature_set_choice``: the rule, the chosen candidate's
    label and every candidate's in-sample and grouped-CV R^2 and MAE, so the manifest
    shows the comparison. ``report`` (e.g. ``print``) receives one line per candidate.
    ``n_jobs`` and ``cluster`` are :func:`train_state_models`'s: all the candidates'
    fits run in parallel.
    """
    if len(candidates) > 1 and cv_splits < 2:
        raise ValueError('choosing a feature set needs grouped cross-validation '
                         f'(cv_splits >= 2), got {cv_splits}')
    models = train_state_models(dataset, state, candidates, settings, random_state, n_jobs,
                                cv_splits, dataset_name, cluster)
    comparison = {}
    for model in models:
        spec = model.features
        cv = model.metrics.get('grouped_cv')
        comparison[spec.label] = {
            'feature_set': spec.feature_set, 'window_s': spec.window_s,
            'sensors': list(spec.sensors),
            **{f'{kind}_{name}': model.metrics[kind][name]
               for kind in ('in_sample', 'grouped_cv') if kind in model.metrics
               for name in ('r2', 'mae')}}
        if report is not None:
            report(f'{state}: {spec.label} on {list(spec.sensors)}, in-sample R^2 '
                   f'{model.metrics["in_sample"]["r2"]:.4f}'
                   + (f', grouped-CV R^2 {cv["r2"]:.4f}' if cv else ''))
    if len(models) == 1:
        return models[0]
    best_r2 = max(model.metrics['grouped_cv']['r2'] for model in models)
    chosen = next(model for model in models
                  if model.metrics['grouped_cv']['r2'] >= best_r2 - CHOICE_TOLERANCE_R2)
    choice = {'rule': FEATURE_SET_RULE, 'chosen': chosen.features.label,
              'candidates': comparison}
    return replace(chosen, selection={**chosen.selection, 'feature_set_choice': choice})


def dataset_info(data_dir, metadata):
    """Return the bundle's description of its training data directory."""
    if not isinstance(metadata.get('simulated'), bool):
        raise ValueError(f'{Path(data_dir) / "pretreatment.json"} must say whether the data '
                         'are simulated ("simulated": true or false)')
    return {'directory': Path(data_dir).name, 'pretreatment_json': metadata,
            'simulated': metadata['simulated'], 'seed': metadata.get('seed')}


def state_file(data_dir, state):
    """Return the path of a state's experiment file in a dataset directory."""
    return Path(data_dir) / f'{state}.csv'
