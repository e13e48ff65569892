"""
Training a mixture bundle's gate: from which expert's setting a window of features comes.

Each expert comes with recordings of its setting (a dataset directory: the study's
seven files, one state varied at a time, or ``joint.csv``, all states at once). The
gate is a regression forest on the setting's label, 1 for a window of the first
expert's data and 0 for the second's, so a leaf holds the share of its training windows
that came from the first setting; the first expert answers where that share is at
least one half. With ``labels='setting'`` one gate serves every state.

A robot's states change while it swims, so the gate also sees windows that straddle a
change: each recording is followed by the next one of its setting (in a study file the
recording of the same rank at each of the next :data:`GRID_STEPS` grid values, so one
state steps; in a joint file the next recording, so every state does), and the windows
over the join carry the setting's label. Without them a window straddling one state's
step, which no recording holds, goes to either expert at random (on the yaw sweep bag:
the joint expert for 1 to 3 s after most steps). Features come from the robot's own
code (``estimation.features``); grouped cross-validation, whole recordings held out,
measures how often a window is sent to its own setting's expert.

With ``labels='experiment'`` each state gets a gate of its own, which labels a study
window 1 only where it comes from that state's own experiment or holds every state at
its nominal value: elsewhere in the study's protocol another state is off nominal, and
the study's model of this state, trained with every other state nominal, is off its
training data, so the joint expert answers this state there (the study file's swept
state is its stem; the first expert's data must be study files).

Tried and not shipped: a gate per state trained on which expert's error of that state
was the smaller on held-out recordings. It helped states off their nominal values in
the study's sweeps, but on the study's own depth sweep it sent a quarter of the windows
to the joint expert (held-out d R^2 0.66 against 0.91), since d's weak signal does not
tell a depth step from a small joint draw; weighting the windows by the squared error
at stake made most gates always pick the joint expert. docs/formation.md has the figures.
"""

from dataclasses import dataclass
import functools
from pathlib import Path

from lateral_line_estimator.estimation.features import features_from_recording
from lateral_line_estimator.estimation.mixture import ExpertGate
from lateral_line_estimator.layout import off_nominal, STATES
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.parallel import workers
from lateral_line_estimator.offline.samples import check_same_pretreatment, recording_groups
from lateral_line_estimator.offline.sklearn_forest import pack_sklearn
from lateral_line_estimator.offline.training import make_forest
import numpy as np
from sklearn.model_selection import GroupKFold

#: Of the windows straddling a join, every TRANSITION_STRIDE-th is kept (one per 0.2 s
#: at 50 Hz): neighbouring windows are nearly the same, and a join would otherwise
#: outweigh the steady windows of its two recordings (1 s of them with 4 s windows).
TRANSITION_STRIDE = 10
#: In a study file a recording is joined to those of the next GRID_STEPS grid values: a
#: robot's steps are often larger than one grid step (the yaw sweep bag's are two).
GRID_STEPS = 3
#: How a gate labels the first expert's windows: every window of its setting, or per
#: state only those of that state's experiment and of the nominal values (docstring).
GATE_LABELS = ('setting', 'experiment')


def _recording_rows(dataset):
    """Return each recording's row indices in stream order, recordings by number."""
    groups = recording_groups(dataset)
    sample = np.asarray(dataset.sample)
    rows = [np.flatnonzero(groups == group) for group in np.unique(groups)]
    rows = [r[np.argsort(sample[r], kind='stable')] for r in rows]
    recording = np.asarray(dataset.recording)
    rows.sort(key=lambda r: recording[r[0]])
    return rows


def _joins(dataset, rows):
    """Return (rows before, rows after) of every join of two recordings of one protocol."""
    if not dataset.swept:
        return list(zip(rows, rows[1:]))
    # The k-th recording of a value and the k-th of each of the next GRID_STEPS values.
    values = np.asarray(dataset.values, dtype=float)
    chains = {}
    for r in rows:
        chains.setdefault(values[r[0]], []).append(r)
    grid = sorted(chains)
    return [(chains[low][k], chains[high][k])
            for i, low in enumerate(grid) for high in grid[i + 1:i + 1 + GRID_STEPS]
            for k in range(min(len(chains[low]), len(chains[high])))]


def _streams(dataset, window):
    """
    Yield (rows, kept) per stream of a file: a recording, or two joined.

    ``rows`` indexes the file in stream order; ``kept`` selects the stream positions
    that become gate windows: all of a recording; of a join, every
    :data:`TRANSITION_STRIDE`-th of those whose ``window`` samples reach back over it.
    """
    rows = _recording_rows(dataset)
    for single in rows:
        yield single, slice(None)
    for before, after in _joins(dataset, rows):
        yield (np.concatenate([before, after]),
               slice(len(before), len(before) + window - 1, TRANSITION_STRIDE))


#: Each file's streams are split into this many tasks for the worker processes.
CHUNKS_PER_FILE = 4


def _chunk_rows(path, spec, pretreatment, chunk):
    """
    Return (features, groups, nominal, groups in the file) of one chunk of a file's streams.

    ``nominal`` (n,) is True for the windows of a study file's streams whose every row
    holds the swept state at its nominal value. The file is read in the worker, so only
    its path travels; every :data:`CHUNKS_PER_FILE`-th stream from ``chunk`` on is taken.
    """
    dataset = read_dataset(path)
    check_same_pretreatment(pretreatment, dataset.metadata, path)
    if spec.uses_imu and dataset.imu is None:
        raise ValueError(f'{path}: the gate uses IMU features ({spec.label}) but the file '
                         'has no IMU columns')
    file_groups = recording_groups(dataset)
    at_nominal = (~off_nominal(dataset.states[0], dataset.values) if dataset.swept
                  else np.zeros(len(dataset), dtype=bool))
    features, groups = [np.empty((0, spec.n_features))], [np.empty(0, dtype=int)]
    nominal = [np.empty(0, dtype=bool)]
    streams = list(_streams(dataset, spec.window_samples(pretreatment.rate_hz)))
    for rows, kept in streams[chunk::CHUNKS_PER_FILE]:
        imu = None if dataset.imu is None else dataset.imu[rows]
        stream = features_from_recording(dataset.hpv[rows], imu, spec,
                                         pretreatment.rate_hz)[kept]
        finite = np.isfinite(stream).all(axis=1)
        features.append(stream[finite])
        groups.append(np.full(finite.sum(), file_groups[rows[-1]]))
        nominal.append(np.full(finite.sum(), at_nominal[rows].all()))
    return (np.concatenate(features), np.concatenate(groups), np.concatenate(nominal),
            int(file_groups.max()) + 1)


@dataclass(frozen=True)
class GateWindows:
    """
    The windows a gate learns from, with where each came from.

    ``features`` (n, k); ``expert`` (n,) the index of the expert whose setting the
    window's file belongs to, in gate order; ``experiment`` (n,) the file's stem (a
    state name for a study file, ``joint``); ``nominal`` (n,) True where the window's
    rows hold a study file's swept state at its nominal value; ``groups`` (n,) the
    recording of each window, unique across files.
    """

    features: np.ndarray
    expert: np.ndarray
    experiment: np.ndarray
    nominal: np.ndarray
    groups: np.ndarray

    def labels(self, state=None):
        """
        Return the gate's label per window (1.0: the first expert's, else 0.0).

        With ``state``, the first expert's windows count only where they come from that
        state's experiment or from the nominal values (``labels='experiment'``).
        """
        first = self.expert == 0
        if state is not None:
            first &= (self.experiment == state) | self.nominal
        return first.astype(float)


def gate_windows(data_dirs, spec, pretreatment, n_jobs=1):
    """
    Return the :class:`GateWindows` of the experts' data.

    ``data_dirs`` is ``{expert: [dataset directories]}`` in gate order; every ``*.csv``
    in each directory is read and must be pretreated as ``pretreatment`` says. Windows
    straddling a join of two recordings are included (module docstring); warm-up rows
    are left out. ``n_jobs`` worker processes share the work.
    """
    tasks, origins = [], []
    for index, (expert, directories) in enumerate(data_dirs.items()):
        paths = sorted(path for directory in directories
                       for path in Path(directory).glob('*.csv'))
        if not paths:
            raise ValueError(f'{directories}: no dataset files (*.csv) for expert {expert!r}')
        for path in paths:
            tasks += [(_chunk_rows, (path, spec, pretreatment, chunk))
                      for chunk in range(CHUNKS_PER_FILE)]
            origins += [(index, path.stem)] * CHUNKS_PER_FILE
    with workers(n_jobs) as pool:
        chunks = pool.run(tasks, progress=True, description='gate windows', unit='chunk')
    parts, offset = {name: [] for name in ('features', 'expert', 'experiment', 'nominal',
                                           'groups')}, 0
    for index, ((rows, chunk_groups, nominal, file_count), (expert, experiment)) in enumerate(
            zip(chunks, origins)):
        parts['features'].append(rows)
        parts['expert'].append(np.full(len(rows), expert))
        parts['experiment'].append(np.full(len(rows), experiment))
        parts['nominal'].append(nominal)
        parts['groups'].append(offset + chunk_groups)
        if index % CHUNKS_PER_FILE == CHUNKS_PER_FILE - 1:
            offset += file_count
    windows = GateWindows(**{name: np.concatenate(values) for name, values in parts.items()})
    for index, expert in enumerate(data_dirs):
        if not np.any(windows.expert == index):
            raise ValueError(f'{data_dirs[expert]}: no recording of expert {expert!r} is '
                             f'longer than the gate window ({spec.window_s} s) after its '
                             'warm-up')
    return windows


def balanced_weights(labels):
    """Return window weights (n,) under which both labels weigh one half in all."""
    first = labels == 1.0
    return np.where(first, 0.5 / max(first.sum(), 1), 0.5 / max((~first).sum(), 1))


def _fit_one(windows, labels, spec, experts, fallback, threshold, settings, cv_splits,
             random_state, n_jobs, dataset, mode):
    """
    Return the :class:`ExpertGate` fitted on ``windows`` with ``labels``.

    ``mode`` is the :data:`GATE_LABELS` entry the labels follow; with ``experiment``
    each label's windows weigh one half in all (:func:`balanced_weights`), so that its
    leaves hold weighted shares.
    """
    features = windows.features
    balanced = mode == 'experiment'
    weights = balanced_weights(labels) if balanced else None
    metrics = {'labels': mode, 'rows': {name: int(np.sum(labels == 1.0 - index))
                                        for index, name in enumerate(experts)}}
    if balanced:
        metrics['balanced'] = True
    if cv_splits:
        held_out = np.empty(len(labels))
        for train, test in GroupKFold(cv_splits).split(features, labels, windows.groups):
            forest = make_forest(spec.n_features, settings, random_state, n_jobs)
            held_out[test] = forest.fit(features[train], labels[train],
                                        sample_weight=None if weights is None else weights[train]
                                        ).predict(features[test])
        first = held_out >= threshold
        metrics['grouped_cv'] = {
            'n_splits': cv_splits,
            'routed_to_own_expert': {
                name: float(np.mean(first[labels == 1.0 - index] == (index == 0)))
                for index, name in enumerate(experts)}}
    forest = make_forest(spec.n_features, settings, random_state, n_jobs).fit(
        features, labels, sample_weight=weights)
    return ExpertGate(features=spec, forest=pack_sklearn(forest),
                      feature_min=features.min(axis=0), feature_max=features.max(axis=0),
                      experts=experts, fallback=fallback, threshold=threshold, metrics=metrics,
                      dataset=dataset,
                      hyperparameters={**settings.to_dict(), 'random_state': random_state})


def fit_gates(data_dirs, spec, pretreatment, settings, fallback, states=STATES,
              labels='setting', threshold=ExpertGate.threshold, cv_splits=3, random_state=0,
              n_jobs=1):
    """
    Return ``{state: ExpertGate}`` trained on the experts' data (:func:`gate_windows`).

    ``settings`` is the forest's ``training.ForestSettings``; ``fallback`` the expert
    that answers where the gate's features cannot be formed; ``labels`` one of
    :data:`GATE_LABELS`: ``setting`` gives every state one shared gate, ``experiment``
    each state its own (module docstring); the first expert answers where a gate's value
    is at least ``threshold``, one value for every gate or, with ``experiment``, a
    ``{state: value}`` of every state's. The metrics record the windows labelled for
    each expert and, over ``cv_splits`` folds of whole recordings (0: none), the share of
    each expert's held-out windows the gate sent to it.
    """
    experts = tuple(data_dirs)
    if len(experts) != 2:
        raise ValueError(f'a gate chooses between exactly two experts, got {list(experts)}')
    if fallback not in experts:
        raise ValueError(f'fallback {fallback!r} is not one of the experts {list(experts)}')
    if labels not in GATE_LABELS:
        raise ValueError(f'gate labels {labels!r}: choose one of {list(GATE_LABELS)}')
    thresholds = _thresholds(threshold, states, labels)
    if labels == 'experiment':
        stems = {path.stem for directory in data_dirs[experts[0]]
                 for path in Path(directory).glob('*.csv')}
        if not stems <= set(STATES):
            raise ValueError(f"gate labels 'experiment' need study files (<state>.csv) for "
                             f'the first expert, {experts[0]!r}; got {sorted(stems)}')
    windows = gate_windows(data_dirs, spec, pretreatment, n_jobs)
    dataset = {name: [Path(directory).name for directory in directories]
               for name, directories in data_dirs.items()}
    fit = functools.partial(_fit_one, windows, spec=spec, experts=experts, fallback=fallback,
                            settings=settings, cv_splits=cv_splits, random_state=random_state,
                            n_jobs=n_jobs, dataset=dataset)
    if labels == 'setting':
        return dict.fromkeys(states, fit(windows.labels(), threshold=thresholds[states[0]],
                                         mode=labels))
    # A state's own experiment is a few percent of the windows; unweighted, a gate sent
    # 30 % of the depth sweep's held-out windows to the joint expert, whose d on the
    # study's protocol is no better than a constant.
    return {state: fit(windows.labels(state), threshold=thresholds[state], mode=labels)
            for state in states}


def _thresholds(threshold, states, labels):
    """Return ``{state: threshold}`` from :func:`fit_gates`' ``threshold``, checked."""
    if isinstance(threshold, dict):
        if labels != 'experiment':
            raise ValueError("a threshold per state needs gate labels 'experiment' (a gate "
                             f'per state), not {labels!r}')
        if set(threshold) != set(states):
            raise ValueError(f'gate thresholds must be given for exactly {list(states)}, got '
                             f'{list(threshold)}')
        thresholds = {state: threshold[state] for state in states}
    else:
        thresholds = dict.fromkeys(states, threshold)
    for state, value in thresholds.items():
        if not 0.0 < value < 1.0:
            raise ValueError(f'gate threshold {value} for {state}: it must lie in (0, 1)')
    return thresholds
