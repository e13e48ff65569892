"""
The study's analysis (METHOD.md) end to end over a list of experiments.

Per experiment: C1 and C2 per sensor and both rankings; per feature set: the M = 1..9
sweep of every method for both rankings (in-sample and grouped CV), M_r by the explicit
rule, per-tree OOB permutation importance and the OOB error against the number of trees
(a forest on all nine sensors), and the study's 80/20 validation at M_r. All fits are
independent tasks run by joblib (``offline.parallel``: local processes or a Dask
cluster, the feature matrices shared once), largest first, with a progress bar.
"""

from dataclasses import asdict, dataclass, field

from lateral_line_estimator.analysis.importance import oob_error_curve, oob_permutation_importance
from lateral_line_estimator.analysis.methods import make_model
from lateral_line_estimator.analysis.scoring import score
from lateral_line_estimator.analysis.selection import DEFAULT_TOLERANCE, select_sensors
from lateral_line_estimator.analysis.sensitivity import CRITERIA, rank_sensors, sensitivity
from lateral_line_estimator.analysis.sweep import canonical, sensor_sets, sweep_task, SweepSettings
from lateral_line_estimator.analysis.validation import holdout_validation
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.layout import SENSORS, STATE_SPECS
from lateral_line_estimator.offline.parallel import workers
import numpy as np

#: Relative cost of one sample in one fit, per task kind, to start the longest first.
_COST = {'RF': 1.0, 'SVR': 0.2, 'BPNN': 0.3, 'REG': 0.001}


@dataclass(frozen=True)
class AnalysisSettings:
    """
    Everything that shapes an analysis run (stored in analysis.json).

    ``sweep`` configures the M sweep; ``final_trees`` is the forest size (the study's
    500) of the importance / OOB-curve forest and of the 80/20 validation;
    ``feature_sets`` the feature sets analysed side by side; ``tolerance`` the M_r rule's
    R^2 tolerance; ``test_fraction`` the validation's test share.
    """

    sweep: SweepSettings = field(default_factory=SweepSettings)
    final_trees: int = 500
    feature_sets: tuple = ('sample',)
    tolerance: float = DEFAULT_TOLERANCE
    test_fraction: float = 0.2

    def to_dict(self):
        """Plain dict for analysis.json."""
        data = asdict(self)
        data['sweep']['methods'] = list(self.sweep.methods)
        data['feature_sets'] = list(self.feature_sets)
        return data

    def oob_checkpoints(self):
        """Return the tree counts at which the OOB error curve is evaluated."""
        grid = np.concatenate(([1, 2, 5], np.arange(10, self.final_trees + 1, 10),
                               [self.sweep.n_trees, self.final_trees]))
        return np.unique(grid[(grid >= 1) & (grid <= self.final_trees)]).astype(int)


@dataclass
class AnalysisResult:
    """
    What an analysis produced.

    ``summary`` is the JSON-ready content of analysis.json; ``predictions`` maps
    ``(experiment, feature_set)`` to the truth, grid levels and the RF predictions at the
    selection (``in_sample``, ``grouped_cv``), arrays in SI units, for the figures.
    """

    summary: dict
    predictions: dict


class _Matrix:
    """The valid rows of one feature matrix with their truth, levels and folds."""

    def __init__(self, experiment, sensors, feature_set, n_splits):
        X = experiment.features(sensors, feature_set)
        rows = ~np.isnan(X).any(axis=1)
        if not rows.any():
            raise ValueError(f'{experiment.name}: no complete {feature_set!r} feature rows; '
                             'are the recordings shorter than the feature window?')
        self.X = X[rows]
        self.y = experiment.target[rows]
        self.levels = experiment.levels[rows]
        self.folds = experiment.folds(n_splits)[rows]

    @property
    def arrays(self):
        """Return the arrays the tasks receive (shared with the workers once)."""
        return self.X, self.y, self.levels, self.folds


def _importance_task(state, X, y, settings, checkpoints):
    """Fit the final-size forest on all sensors; return importance and the OOB curve."""
    forest = make_model('RF', state, X.shape[1], n_trees=settings.final_trees,
                        seed=settings.sweep.seed).fit(X, y)
    importance = oob_permutation_importance(forest, X, y, seed=settings.sweep.seed)
    trees, mse = oob_error_curve(forest, X, y, checkpoints)
    return {'importance': importance, 'oob_curve': {'n_trees': trees.tolist(),
                                                    'mse': mse.tolist()}}


def _validation_task(state, X, y, levels, settings):
    """Run the study's 80/20 validation of the final-size forest on the selection."""
    model = make_model('RF', state, X.shape[1], n_trees=settings.final_trees,
                       seed=settings.sweep.seed)
    return holdout_validation(model, X, y, levels, settings.test_fraction,
                              settings.sweep.seed)


def _run_tasks(pool, tasks, progress, description):
    """Run ``{key: (cost, function, args)}`` tasks, costliest first; return ``{key: result}``."""
    order = sorted(tasks, key=lambda key: -tasks[key][0])
    results = pool.run([tasks[key][1:] for key in order], progress, description,
                       ignored=(UserWarning,))
    return dict(zip(order, results))


def _describe(experiment):
    """Return the experiment's header in analysis.json: what was analysed."""
    spec = STATE_SPECS[experiment.state]
    return {'state': experiment.state, 'description': spec.description,
            'protocol': experiment.protocol, 'unit': spec.unit,
            'report_unit': spec.report_unit, 'report_scale': spec.report_scale,
            'source': experiment.source, 'n_samples': experiment.n_samples,
            'n_recordings': len(np.unique(experiment.groups)),
            'values': np.unique(experiment.levels).tolist()}


def run_analysis(experiments, settings=AnalysisSettings(), n_jobs=1, progress=True,
                 cluster=None):
    """
    Analyse ``experiments`` (a list of :class:`Experiment`); return an AnalysisResult.

    ``n_jobs`` is joblib's worker count (-1: all cores); ``cluster`` (an
    ``offline.cluster.Cluster``) runs the fits on its Dask workers instead, with the
    same results; ``progress`` shows tqdm bars on standard error. Metrics are in SI
    units.
    """
    names = [experiment.name for experiment in experiments]
    if len(set(names)) != len(names):
        raise ValueError(f'experiment names repeat: {names}')
    sweep = settings.sweep
    summary, rankings, matrices, tasks = {}, {}, {}, {}
    for experiment in experiments:
        criteria = sensitivity(experiment.hpv, experiment.levels)
        rankings[experiment.name] = {c: rank_sensors(criteria[c]) for c in CRITERIA}
        summary[experiment.name] = dict(_describe(experiment), sensitivity=criteria,
                                        rankings={c: list(order) for c, order
                                                  in rankings[experiment.name].items()},
                                        feature_sets={})
        sets = {canonical(s) for ss in sensor_sets(rankings[experiment.name]).values()
                for s in ss}
        for feature_set in settings.feature_sets:
            for sensors in sets:
                matrix = _Matrix(experiment, sensors, feature_set, sweep.n_splits)
                matrices[experiment.name, feature_set, sensors] = matrix
                for method in sweep.methods:
                    trees = sweep.n_trees if method == 'RF' else 1
                    cost = _COST[method] * len(matrix.y) * trees
                    tasks['sweep', experiment.name, feature_set, method, sensors] = (
                        cost, sweep_task, (method, experiment.state, matrix.X, matrix.y,
                                           matrix.folds, sweep))
            matrix = matrices[experiment.name, feature_set, canonical(SENSORS)]
            tasks['importance', experiment.name, feature_set] = (
                len(matrix.y) * settings.final_trees * 2, _importance_task,
                (experiment.state, matrix.X, matrix.y, settings, settings.oob_checkpoints()))
    shared = [array for matrix in matrices.values() for array in matrix.arrays]
    with workers(n_jobs, cluster, shared) as pool:
        results = _run_tasks(pool, tasks, progress, 'sweep and importance')
        predictions = _select_and_validate(experiments, settings, summary, rankings,
                                           matrices, results, pool, progress)
    return AnalysisResult(summary={'settings': settings.to_dict(), 'experiments': summary},
                          predictions=predictions)


def _select_and_validate(experiments, settings, summary, rankings, matrices, results, pool,
                         progress):
    """
    Select the sensors of every feature set from the sweep and run their validation.

    Fills ``summary`` with each feature set's entry; returns the predictions of
    :class:`AnalysisResult`.
    """
    predictions, validations = {}, {}
    for experiment in experiments:
        for feature_set in settings.feature_sets:
            def matrix_of(sensors):
                return matrices[experiment.name, feature_set, sensors]

            entry = _feature_set_summary(experiment.name, feature_set,
                                         rankings[experiment.name], results, matrix_of,
                                         settings)
            summary[experiment.name]['feature_sets'][feature_set] = entry
            chosen = canonical(entry['selection']['sensors'])
            fit = results['sweep', experiment.name, feature_set, 'RF', chosen]
            matrix = matrix_of(chosen)
            predictions[experiment.name, feature_set] = {
                'truth': matrix.y, 'levels': matrix.levels,
                'in_sample': fit['in_sample'], 'grouped_cv': fit['grouped_cv']}
            validations['validation', experiment.name, feature_set] = (
                len(matrix.y) * settings.final_trees, _validation_task,
                (experiment.state, matrix.X, matrix.y, matrix.levels, settings))
    for (_, name, feature_set), metrics in _run_tasks(pool, validations, progress,
                                                      '80/20 validation').items():
        summary[name]['feature_sets'][feature_set]['validation'] = metrics
    return predictions


def _feature_set_summary(name, feature_set, rankings, results, matrix_of, settings):
    """
    Assemble one feature set's sweep, selection and importance of experiment ``name``.

    ``matrix_of(sensors)`` returns the feature matrix of a canonical sensor set.
    """
    sweep = {}
    for method in settings.sweep.methods:
        sweep[method] = {}
        for criterion, sets in sensor_sets(rankings).items():
            sweep[method][criterion] = {}
            for m, sensors in enumerate(sets, start=1):
                key = canonical(sensors)
                fit = results['sweep', name, feature_set, method, key]
                truth = matrix_of(key).y
                sweep[method][criterion][str(m)] = {
                    'sensors': list(sensors),
                    'in_sample': score(truth, fit['in_sample']),
                    'grouped_cv': score(truth, fit['grouped_cv']),
                    **fit['facts']}
    rf_r2 = {criterion: {int(m): entry['grouped_cv']['r2'] for m, entry in by_m.items()}
             for criterion, by_m in sweep['RF'].items()}
    selection = select_sensors(rankings, rf_r2, settings.tolerance)
    chosen = canonical(selection.sensors)
    fit = results['sweep', name, feature_set, 'RF', chosen]
    data = matrix_of(chosen)
    forest = results['importance', name, feature_set]
    names = FeatureSpec(feature_set, SENSORS).names
    importance = forest['importance']['importance']
    return {
        'features': list(FeatureSpec(feature_set, selection.sensors).names),
        'sweep': sweep,
        'selection': dict(selection.to_dict(), n_trees=settings.sweep.n_trees,
                          in_sample=score(data.y, fit['in_sample'], data.levels),
                          grouped_cv=score(data.y, fit['grouped_cv'], data.levels)),
        'importance': dict({key: array.tolist() for key, array in forest['importance'].items()},
                           features=list(names), n_trees=settings.final_trees,
                           order=[names[i] for i in np.argsort(-importance, kind='stable')]),
        'oob_curve': forest['oob_curve'],
    }
