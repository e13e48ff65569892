"""
Model bundles: the trained forests the robot loads, in files that never run pickle.

A bundle is a directory holding ``manifest.json`` and one ``<state>.npz`` per state.
The manifest records, per state, the feature spec (feature set, sensors in rank order,
M_r, window), training ranges, metrics, forest limits, software versions and the SHA-256
of the state's file; bundle-wide, the pretreatment settings (the estimator runs one
pretreatment stream), the dataset and whether it was simulated. Each ``.npz`` holds the
forest's plain arrays (:meth:`PackedForest.to_arrays`, keys prefixed ``forest_``) and
the training range of each feature. :func:`load_bundle` checks all of it and raises
:class:`BundleError` naming the file and the problem. docs/model_bundle.md documents
every field; training writes bundles with ``offline.bundle_writer.write_bundle``.
"""

from dataclasses import dataclass, field
import hashlib
import io
import json
import math
from pathlib import Path
import zipfile

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.estimation.forest import PackedForest
from lateral_line_estimator.estimation.pretreatment import PretreatmentSettings
from lateral_line_estimator.layout import SENSORS, STATE_SPECS, STATES
import numpy as np

#: Version of the bundle layout; the loader refuses any other.
FORMAT_VERSION = 1
#: Value of the manifest's ``format`` field.
FORMAT_NAME = 'lateral_line_estimator model bundle'
MANIFEST_NAME = 'manifest.json'
FOREST_PREFIX = 'forest_'


class BundleError(ValueError):
    """A model bundle that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class StateModel:
    """
    One state's trained model with everything needed to use and judge it.

    ``unit`` is the state's SI unit; ``feature_min``/``feature_max`` (k,) the training
    range of each feature (Pa for HPVs); ``state_min``/``state_max`` the training range
    of the state in its unit; ``metrics`` the grouped-CV and in-sample figures;
    ``hyperparameters`` the forest's size limits and seed; ``selection`` how the
    sensors were chosen; ``dataset`` the experiment file it was trained on.
    """

    state: str
    unit: str
    features: FeatureSpec
    forest: PackedForest
    feature_min: np.ndarray
    feature_max: np.ndarray
    state_min: float
    state_max: float
    metrics: dict = field(default_factory=dict)
    hyperparameters: dict = field(default_factory=dict)
    selection: dict = field(default_factory=dict)
    dataset: dict = field(default_factory=dict)
    description: str = ''

    def predict(self, features):
        """Return the state (n,) in its SI unit for feature rows (n, k)."""
        return self.forest.predict(features)


@dataclass(frozen=True)
class ModelBundle:
    """A loaded, checked bundle: one pretreatment and a model per state."""

    path: Path
    manifest: dict
    pretreatment: PretreatmentSettings
    models: dict
    simulated: bool


def sha256_hex(data):
    """Return the SHA-256 of ``data`` (bytes) as hex, as the manifest records it."""
    return hashlib.sha256(data).hexdigest()


class _Checker:
    """Raises BundleError prefixed with the file being checked."""

    def __init__(self, file_path):
        self.file_path = file_path

    def fail(self, problem):
        raise BundleError(f'{self.file_path}: {problem}')

    def require(self, condition, problem):
        if not condition:
            self.fail(problem)

    def get(self, mapping, key, kind, where):
        self.require(isinstance(mapping, dict) and key in mapping, f'{where} has no {key!r}')
        value = mapping[key]
        # bool is an int subclass: a flag is not a number and a number is not a flag.
        if kind is bool:
            valid = isinstance(value, bool)
        else:
            valid = isinstance(value, kind) and not isinstance(value, bool)
        self.require(valid, f'{where}.{key} has the wrong type {type(value).__name__}')
        return value


def _read_manifest(path):
    manifest_path = path / MANIFEST_NAME
    check = _Checker(manifest_path)
    try:
        manifest = json.loads(manifest_path.read_text())
    except FileNotFoundError:
        check.fail('missing: not a model bundle directory')
    except (OSError, UnicodeDecodeError) as error:
        check.fail(f'unreadable: {error}')
    except json.JSONDecodeError as error:
        check.fail(f'malformed JSON: {error}')
    check.require(isinstance(manifest, dict), 'the manifest must be a JSON object')
    check.require(manifest.get('format') == FORMAT_NAME,
                  f'format is {manifest.get("format")!r}, expected {FORMAT_NAME!r}')
    version = manifest.get('format_version')
    check.require(version == FORMAT_VERSION,
                  f'unknown format version {version!r}; this loader reads {FORMAT_VERSION}')
    check.get(manifest, 'simulated', bool, 'manifest')
    check.get(manifest, 'states', dict, 'manifest')
    try:
        pretreatment = PretreatmentSettings.from_dict(
            check.get(manifest, 'pretreatment', dict, 'manifest'))
    except (TypeError, ValueError) as error:
        check.fail(f'bad pretreatment settings: {error}')
    return manifest, pretreatment, check


def _float_list(check, entry, key, length, where):
    values = check.get(entry, key, list, where)
    check.require(len(values) == length, f'{where}.{key} has {len(values)} values, '
                                         f'expected {length}')
    check.require(all(isinstance(v, (int, float)) and not isinstance(v, bool)
                      and math.isfinite(v) for v in values),
                  f'{where}.{key} must hold finite numbers')
    return np.array(values, dtype=float)


def _load_npz(file_path, expected_sha256):
    check = _Checker(file_path)
    try:
        data = file_path.read_bytes()
    except FileNotFoundError:
        check.fail('missing state file')
    except OSError as error:
        check.fail(f'unreadable: {error}')
    # The checksum is verified before the bytes are parsed at all.
    digest = sha256_hex(data)
    check.require(digest == expected_sha256,
                  f'checksum mismatch: SHA-256 {digest}, manifest says {expected_sha256}')
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError, KeyError) as error:
        check.fail(f'not a plain-array .npz (pickled objects are refused): {error}')
    for key, array in arrays.items():
        check.require(array.dtype.kind in 'biuf',
                      f'array {key!r} has dtype {array.dtype}; only numeric arrays are allowed')
        check.require(array.dtype.kind != 'f' or np.isfinite(array).all(),
                      f'array {key!r} holds NaN or infinite values')
    return arrays, check


def _load_state(path, state, entry, available_sensors, manifest_check):
    where = f'states.{state}'
    manifest_check.require(isinstance(entry, dict), f'{where} must be an object')
    file_name = manifest_check.get(entry, 'file', str, where)
    manifest_check.require(Path(file_name).name == file_name and file_name.endswith('.npz'),
                           f'{where}.file {file_name!r} must be a .npz name in the bundle')
    unit = manifest_check.get(entry, 'unit', str, where)
    manifest_check.require(unit == STATE_SPECS[state].unit,
                           f'{where}.unit is {unit!r}, but {state} is in '
                           f'{STATE_SPECS[state].unit!r}')
    try:
        spec = FeatureSpec.from_dict(manifest_check.get(entry, 'features', dict, where))
    except (TypeError, ValueError) as error:
        manifest_check.fail(f'{where}.features: {error}')
    missing = [name for name in spec.sensors if name not in available_sensors]
    manifest_check.require(not missing, f'{state} needs sensor(s) {missing} that the robot '
                                        f'does not have (available: {list(available_sensors)})')
    feature_min = _float_list(manifest_check, entry, 'feature_min', spec.n_features, where)
    feature_max = _float_list(manifest_check, entry, 'feature_max', spec.n_features, where)
    state_min = manifest_check.get(entry, 'state_min', (int, float), where)
    state_max = manifest_check.get(entry, 'state_max', (int, float), where)
    manifest_check.require(math.isfinite(state_min) and math.isfinite(state_max)
                           and state_min <= state_max,
                           f'{where}: bad state range [{state_min}, {state_max}]')
    arrays, check = _load_npz(path / file_name, manifest_check.get(entry, 'sha256', str, where))
    for key, expected in (('feature_min', feature_min), ('feature_max', feature_max)):
        check.require(key in arrays, f'no array {key!r}')
        check.require(np.array_equal(arrays[key], expected),
                      f'{key} differs from the one in the manifest')
    try:
        forest = PackedForest.from_arrays(arrays, prefix=FOREST_PREFIX)
    except (ValueError, KeyError, TypeError, IndexError) as error:
        check.fail(f'bad forest arrays: {error}')
    check.require(forest.n_features == spec.n_features,
                  f'the forest takes {forest.n_features} features, the spec names '
                  f'{spec.n_features} ({list(spec.names)})')
    return StateModel(
        state=state, unit=unit, features=spec, forest=forest, feature_min=feature_min,
        feature_max=feature_max, state_min=float(state_min), state_max=float(state_max),
        metrics=entry.get('metrics', {}), hyperparameters=entry.get('hyperparameters', {}),
        selection=entry.get('selection', {}), dataset=entry.get('dataset', {}),
        description=entry.get('description', ''))


def load_bundle(path, states=None, available_sensors=SENSORS):
    """
    Load and check the bundle in directory ``path``.

    ``states`` limits loading to those states (each must be in the bundle; default: all
    the bundle has); ``available_sensors`` are the sensors the robot has, and a model
    needing another one is refused. Raises :class:`BundleError` on any problem.
    """
    path = Path(path)
    manifest, pretreatment, check = _read_manifest(path)
    entries = manifest['states']
    unknown = sorted(set(entries) - set(STATES))
    check.require(not unknown, f'unknown state(s) {unknown}; known: {list(STATES)}')
    wanted = [state for state in STATES if state in entries] if states is None else list(states)
    check.require(wanted, 'the bundle holds no state model')
    for state in wanted:
        check.require(state in entries, f'no model for state {state!r}; the bundle has '
                                        f'{sorted(entries, key=STATES.index)}')
    models = {state: _load_state(path, state, entries[state], tuple(available_sensors), check)
              for state in wanted}
    return ModelBundle(path=path, manifest=manifest, pretreatment=pretreatment,
                       models=models, simulated=manifest['simulated'])
