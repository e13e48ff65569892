"""
A dataset's rows as learning samples: true values, recordings, features, folds.

Training, evaluation and the analysis all see a dataset (``offline.datasets``) through
these functions, so they agree on what a sample, a recording and a held-out fold are,
and form features with the robot's own code (``estimation.features``).
"""

from pathlib import Path

from lateral_line_estimator.estimation.features import features_from_recording
from lateral_line_estimator.estimation.pretreatment import PretreatmentSettings, SmoothingSettings
from lateral_line_estimator.layout import STATES
from lateral_line_estimator.offline.datasets import METADATA_FILE, read_dataset
import numpy as np


def state_values(dataset, state):
    """Return the true values (n,) in SI units of ``state`` in a study or joint dataset."""
    values = np.asarray(dataset.values, dtype=float)
    if values.ndim == 2:
        return values[:, STATES.index(state)]
    present = set(np.atleast_1d(dataset.states))
    if state not in present:
        raise ValueError(f'the dataset varies {sorted(present)}, not {state!r}')
    return values


def recording_groups(dataset):
    """
    Return one integer id per row naming its recording.

    A study file's recording numbers may restart at each value, so there a recording is
    the pair (value, recording). A joint file numbers its recordings distinctly, and a
    recording's states may change during it (``simulate --joint-stepped``), so there the
    number alone names it. Holding out a group holds out one whole recording.
    """
    recording = np.asarray(dataset.recording, dtype=float)
    values = np.asarray(dataset.values, dtype=float)
    keys = recording[:, None] if values.ndim == 2 else np.column_stack([recording, values])
    return np.unique(keys, axis=0, return_inverse=True)[1].reshape(-1)


def dataset_features(dataset, spec, rate_hz):
    """
    Return the features (n, k) of every row, computed recording by recording.

    Rows of a recording are taken in ``sample`` order, as a stream would see them;
    warm-up rows are NaN (drop them with ``np.isfinite(X).all(axis=1)``).
    """
    groups = recording_groups(dataset)
    features = np.full((len(groups), spec.n_features), np.nan)
    for group in np.unique(groups):
        rows = np.flatnonzero(groups == group)
        rows = rows[np.argsort(np.asarray(dataset.sample)[rows], kind='stable')]
        imu = None if dataset.imu is None else dataset.imu[rows]
        features[rows] = features_from_recording(dataset.hpv[rows], imu, spec, rate_hz)
    return features


def dataset_rate_hz(dataset):
    """Return the sample rate in Hz recorded in the dataset's pretreatment.json."""
    return pretreatment_of(dataset.metadata, metadata_path(dataset)).rate_hz


def metadata_path(dataset):
    """Return the path of the dataset's pretreatment.json (whether it exists or not)."""
    return Path(dataset.path).parent / METADATA_FILE


def pretreatment_of(metadata, where=METADATA_FILE):
    """
    Return the :class:`PretreatmentSettings` the HPVs of a dataset were formed with.

    ``metadata`` is the dataset's pretreatment.json: its ``pretreatment`` entry, or for
    files that give only ``rate_hz``, ``smoothing`` and ``tare_samples``, those with the
    remaining settings at their defaults. The robot must run the same. A missing file
    ({}), a missing entry or a bad value raises ``ValueError`` naming ``where``.
    """
    try:
        if 'pretreatment' in metadata:
            return PretreatmentSettings.from_dict(metadata['pretreatment'])
        if 'rate_hz' not in metadata or 'smoothing' not in metadata:
            raise ValueError("missing or without 'rate_hz' and 'smoothing': it says how the "
                             "HPVs were formed (written by 'lateral-line simulate'; "
                             'docs/datasets.md)')
        settings = {'rate_hz': float(metadata['rate_hz']),
                    'smoothing': SmoothingSettings.from_dict(metadata['smoothing'])}
        if 'tare_samples' in metadata:
            settings['tare_samples'] = int(metadata['tare_samples'])
        return PretreatmentSettings(**settings)
    except (TypeError, ValueError, AttributeError) as error:
        raise ValueError(f'{where}: {error}') from None


def recording_folds(dataset, state, n_splits=5):
    """
    Return the grouped cross-validation fold (0..n_splits-1) of every row, by recording.

    Whole recordings are held out. In a study file the recordings of each value, in id
    order, go to folds 0, 1, 2, ... in turn, so with five recordings per value every
    fold holds out one recording of every value and no value is ever unseen in
    training. Joint-protocol recordings go to the folds in id order. Training and the
    analysis use these folds, so both report the same held-out figures.
    """
    if n_splits < 2:
        raise ValueError(f'n_splits must be at least 2, got {n_splits}')
    values = state_values(dataset, state)
    strata = values if np.ndim(dataset.values) == 1 else np.zeros(len(values))
    groups = recording_groups(dataset)
    folds = np.empty(len(values), dtype=int)
    for stratum in np.unique(strata):
        rows = strata == stratum
        folds[rows] = np.unique(groups[rows], return_inverse=True)[1] % n_splits
    if len(np.unique(folds)) < 2:
        raise ValueError(f'{state} in {dataset.path}: grouped cross-validation needs at '
                         'least two recordings per value')
    return folds


def check_same_pretreatment(bundle_settings, dataset_metadata, where):
    """
    Raise ``ValueError`` if a dataset's HPVs were not formed as the bundle expects.

    A forest applied to HPVs smoothed differently, or sampled at another rate, sees
    other features than it was trained on, and its figures would mean nothing.
    """
    formed = pretreatment_of(dataset_metadata)
    if (formed.rate_hz, formed.smoothing) != (bundle_settings.rate_hz, bundle_settings.smoothing):
        raise ValueError(f'{where}: the data were pretreated at {formed.rate_hz} Hz with '
                         f'smoothing {formed.smoothing.to_dict()}, the bundle expects '
                         f'{bundle_settings.rate_hz} Hz with '
                         f'{bundle_settings.smoothing.to_dict()}')


def bundle_datasets(bundle, data_dir):
    """
    Return ``{state: (model, dataset)}`` for every model of ``bundle`` with data in ``data_dir``.

    A state's data are ``DATA/<state>.csv`` or, where that is missing, ``DATA/joint.csv``
    (each file read once); every file must be pretreated as the bundle expects
    (:func:`check_same_pretreatment`). No data for any state is a ``ValueError``.
    """
    data_dir = Path(data_dir)
    cache, found = {}, {}
    for state, model in bundle.models.items():
        path = data_dir / f'{state}.csv'
        if not path.exists():
            path = data_dir / 'joint.csv'
        if not path.exists():
            continue
        if path not in cache:
            cache[path] = read_dataset(path)
            check_same_pretreatment(bundle.pretreatment, cache[path].metadata, path)
        found[state] = (model, cache[path])
    if not found:
        raise ValueError(f'{data_dir}: no <state>.csv or joint.csv for the states '
                         f'{list(bundle.models)}')
    return found
