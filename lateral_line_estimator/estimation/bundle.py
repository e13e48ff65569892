"""
Model bundles: the trained forests the robot loads, in files that never run pickle.

A bundle is a directory holding ``manifest.json`` and one ``<state>.npz`` per state.
The manifest records, per state, the feature spec (feature set, sensors in rank order,
M_r, window), training ranges, metrics, forest limits, software versions and the SHA-256
of the state's file; bundle-wide, the pretreatment settings (the estimator runs one
pretreatment stream), the dataset and whether it was simulated. Each ``.npz`` holds the
forest's plain arrays (:meth:`PackedForest.to_arrays`, keys prefixed ``forest_``) and
the training range of each feature; ``manifest.sha256`` the SHA-256 of
``manifest.json`` in ``sha256sum`` format. :func:`load_bundle` checks all of it and
raises :class:`BundleError` naming the file and the problem: sizes are capped before
anything is read, only regular files (no symbolic links, no devices) and only the
expected ``.npz`` members are read, each member's declared shape is checked against
its size before it is allocated, every manifest field's type and range is checked, and
the forests' leaves must lie in the state's training range. docs/model_bundle.md
documents every field; training writes bundles with ``offline.bundle_writer.write_bundle``.

A mixture bundle's manifest has ``experts`` (two sub-folders, each a complete bundle)
and ``gates`` (a forest per state) in place of ``states`` (``estimation.mixture``); each
expert is checked as above, and each gate like a state whose leaves must be shares in
[0, 1].
"""

from dataclasses import dataclass, field
import hashlib
import io
import json
import math
import os
from pathlib import Path
import stat
import zipfile

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.estimation.forest import COUNTS, NODE_ARRAYS, PackedForest
from lateral_line_estimator.estimation.mixture import ExpertGate, GatedModel
from lateral_line_estimator.estimation.pretreatment import PretreatmentSettings
from lateral_line_estimator.estimation.uncertainty import StdCalibration, UNCALIBRATED
from lateral_line_estimator.layout import SENSORS, STATE_SPECS, STATES
import numpy as np

#: Version of the bundle layout; the loader refuses any other.
FORMAT_VERSION = 1
#: Value of the manifest's ``format`` field.
FORMAT_NAME = 'lateral_line_estimator model bundle'
MANIFEST_NAME = 'manifest.json'
#: The manifest's own checksum: ``<sha256 hex>  manifest.json``, as ``sha256sum`` writes.
MANIFEST_CHECKSUM_NAME = 'manifest.sha256'
FOREST_PREFIX = 'forest_'
#: The arrays a state file holds; any other member is refused unread.
STATE_ARRAYS = frozenset((*(FOREST_PREFIX + name for name in (*NODE_ARRAYS, 'roots', *COUNTS)),
                          'feature_min', 'feature_max'))
#: Size caps, bytes. The shipped bundles are far below (manifest 62 KB, largest state file
#: 1.7 MB, 11.5 MB in all); the caps leave room for fully grown 500-tree forests (about
#: 100 MB each) and stop a crafted or careless file from exhausting the robot's memory.
MAX_MANIFEST_BYTES = 8 * 2 ** 20
MAX_STATE_FILE_BYTES = 512 * 2 ** 20
MAX_ARRAY_BYTES = 512 * 2 ** 20
MAX_BUNDLE_ARRAY_BYTES = 2 * 2 ** 30
#: Deepest nesting of objects and lists the manifest may have (the shipped ones: 8).
MAX_MANIFEST_DEPTH = 32
#: Where a state's training range may lie, per unit: beyond these no flume goes.
PLAUSIBLE_STATE_RANGE = {'m': (-10.0, 10.0), 'rad': (-math.pi, math.pi), 'Hz': (0.0, 100.0)}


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
    sensors were chosen; ``dataset`` the experiment file it was trained on;
    ``uncertainty`` how its published std follows from the tree spread
    (``estimation.uncertainty``), with how it was fitted in ``uncertainty_fit``.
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
    uncertainty: StdCalibration = UNCALIBRATED
    uncertainty_fit: dict = field(default_factory=dict)

    @property
    def feature_specs(self):
        """Return the feature specs this state needs (one; a mixture's state needs more)."""
        return (self.features,)

    def warmup_samples(self, rate_hz):
        """Return the samples before this state's features exist."""
        return self.features.warmup_samples(rate_hz)

    def predict(self, features):
        """Return the state (n,) in its SI unit for feature rows (n, k)."""
        return self.forest.predict(features)

    def predict_with_std(self, features):
        """Return the state (n,) and its calibrated std (n,), SI units, for rows (n, k)."""
        mean, tree_std = self.forest.predict_with_std(features)
        return mean, self.uncertainty.apply(tree_std)


def feature_limits(model, range_margin):
    """
    Return (low, high) (k,): the features' training range widened by ``range_margin``.

    ``model`` is a :class:`StateModel` or a mixture's gate (``feature_min`` and
    ``feature_max``); each feature's range grows by ``range_margin`` times its span on
    either side. The estimator flags a window with a feature outside ``OUT_OF_RANGE``,
    and ``evaluate`` counts the rows inside (``in_range``) with the same limits.
    """
    margin = range_margin * (model.feature_max - model.feature_min)
    return model.feature_min - margin, model.feature_max + margin


@dataclass(frozen=True)
class ModelBundle:
    """
    A loaded, checked bundle: one pretreatment and a model per state.

    ``models`` maps each state to its :class:`StateModel`, or in a mixture bundle to its
    :class:`~lateral_line_estimator.estimation.mixture.GatedModel` (the experts' models
    and its gate); a mixture also has its two expert bundles in ``experts``
    ({name: ModelBundle}).
    """

    path: Path
    manifest: dict
    pretreatment: PretreatmentSettings
    models: dict
    simulated: bool
    experts: dict = field(default_factory=dict)

    @property
    def is_mixture(self):
        """Return True for a mixture bundle (two experts, a gate per state)."""
        return bool(self.experts)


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


def _read_capped(check, file_path, cap, missing):
    """
    Return the bytes of regular file ``file_path``, at most ``cap``; else fail.

    A symbolic link (one to /dev/zero reads for ever), a device or a FIFO is refused
    before it is opened, and the file is opened without following links.
    """
    try:
        info = os.lstat(file_path)
    except FileNotFoundError:
        check.fail(missing)
    except OSError as error:
        check.fail(f'unreadable: {error}')
    check.require(not stat.S_ISLNK(info.st_mode),
                  'is a symbolic link; bundle files must be regular files')
    check.require(stat.S_ISREG(info.st_mode), 'is not a regular file')
    check.require(info.st_size <= cap, f'{info.st_size} bytes, more than the {cap} allowed')
    try:
        descriptor = os.open(file_path, os.O_RDONLY | getattr(os, 'O_NOFOLLOW', 0))
        with os.fdopen(descriptor, 'rb') as stream:
            data = stream.read(cap + 1)
    except OSError as error:
        check.fail(f'unreadable: {error}')
    check.require(len(data) <= cap, f'more than the {cap} bytes allowed')
    return data


def _depth(value):
    """Return the nesting depth of a JSON value (0 for a scalar), iteratively."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (dict, list)):
            level += 1
            deepest = max(deepest, level)
            stack.extend((child, level) for child in
                         (item.values() if isinstance(item, dict) else item))
    return deepest


def _read_manifest(path):
    manifest_path = path / MANIFEST_NAME
    check = _Checker(manifest_path)
    data = _read_capped(check, manifest_path, MAX_MANIFEST_BYTES,
                        'missing: not a model bundle directory')
    checksum_path = path / MANIFEST_CHECKSUM_NAME
    recorded = _read_capped(
        _Checker(checksum_path), checksum_path, 1024,
        f'missing: the manifest has no checksum (write it with `sha256sum {MANIFEST_NAME} > '
        f'{MANIFEST_CHECKSUM_NAME}` in the bundle once the manifest is checked)').split()
    _Checker(checksum_path).require(
        len(recorded) == 2 and recorded[1] == MANIFEST_NAME.encode(),
        f'must read "<sha256 hex>  {MANIFEST_NAME}"')
    digest = sha256_hex(data)
    check.require(recorded[0] == digest.encode(),
                  f'checksum mismatch: SHA-256 {digest}, {MANIFEST_CHECKSUM_NAME} says '
                  f'{recorded[0][:64].decode("ascii", "replace")}')
    try:
        manifest = json.loads(data.decode('utf-8'))
    except UnicodeDecodeError as error:
        check.fail(f'unreadable: {error}')
    except json.JSONDecodeError as error:
        check.fail(f'malformed JSON: {error}')
    except RecursionError:
        check.fail(f'nested deeper than the {MAX_MANIFEST_DEPTH} levels allowed')
    check.require(_depth(manifest) <= MAX_MANIFEST_DEPTH,
                  f'nested deeper than the {MAX_MANIFEST_DEPTH} levels allowed')
    check.require(isinstance(manifest, dict), 'the manifest must be a JSON object')
    check.require(manifest.get('format') == FORMAT_NAME,
                  f'format is {manifest.get("format")!r}, expected {FORMAT_NAME!r}')
    version = manifest.get('format_version')
    check.require(version == FORMAT_VERSION,
                  f'unknown format version {version!r}; this loader reads {FORMAT_VERSION}')
    check.get(manifest, 'simulated', bool, 'manifest')
    for key, kind in (('created_utc', str), ('software', dict), ('dataset', dict)):
        if key in manifest:
            check.get(manifest, key, kind, 'manifest')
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


def _npz_members(check, archive, budget):
    """
    Return the .npz's members {array name: ZipInfo} after checking names and sizes.

    Only :data:`STATE_ARRAYS` may be there (an unexpected member is never read), each
    once, each at most :data:`MAX_ARRAY_BYTES` uncompressed, and all together within
    what is left of the bundle's ``budget`` (bytes, a one-item list it decreases).
    """
    members = {}
    for info in archive.infolist():
        name = info.filename[:-4] if info.filename.endswith('.npy') else info.filename
        check.require(name in STATE_ARRAYS, f'unexpected member {info.filename!r} (only the '
                                            'forest arrays and feature ranges are read)')
        check.require(name not in members, f'member {info.filename!r} appears twice')
        check.require(info.file_size <= MAX_ARRAY_BYTES,
                      f'member {info.filename!r} unpacks to {info.file_size} bytes, more than '
                      f'the {MAX_ARRAY_BYTES} allowed')
        members[name] = info
    total = sum(info.file_size for info in members.values())
    check.require(total <= budget[0], f'its arrays unpack to {total} bytes, more than the '
                                      f'{budget[0]} left of the bundle cap '
                                      f'{MAX_BUNDLE_ARRAY_BYTES}')
    budget[0] -= total
    return members


def _read_member(check, archive, name, info):
    """Return one member's array; its header must declare no more data than it holds."""
    with archive.open(info) as stream:
        version = np.lib.format.read_magic(stream)
        check.require(version in ((1, 0), (2, 0)), f'array {name!r}: npy format {version}')
        header = np.lib.format.read_array_header_1_0 if version == (1, 0) \
            else np.lib.format.read_array_header_2_0
        shape, _, dtype = header(stream)
        check.require(not dtype.hasobject, f'not a plain-array .npz (pickled objects are '
                                           f'refused): array {name!r} holds Python objects')
        check.require(dtype.kind in 'biuf',
                      f'array {name!r} has dtype {dtype}; only numeric arrays are allowed')
        declared = math.prod(shape) * dtype.itemsize
        check.require(declared <= info.file_size,
                      f'array {name!r} declares shape {shape} ({declared} bytes) in a member '
                      f'of {info.file_size} bytes')
    with archive.open(info) as stream:
        return np.lib.format.read_array(stream, allow_pickle=False)


def _load_npz(file_path, expected_sha256, budget):
    check = _Checker(file_path)
    data = _read_capped(check, file_path, MAX_STATE_FILE_BYTES, 'missing state file')
    # The checksum is verified before the bytes are parsed at all.
    digest = sha256_hex(data)
    check.require(digest == expected_sha256,
                  f'checksum mismatch: SHA-256 {digest}, manifest says {expected_sha256}')
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            members = _npz_members(check, archive, budget)
            arrays = {name: _read_member(check, archive, name, info)
                      for name, info in members.items()}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError, KeyError,
            NotImplementedError) as error:
        if isinstance(error, BundleError):
            raise
        check.fail(f'not a plain-array .npz (pickled objects are refused): {error}')
    for key, array in arrays.items():
        check.require(array.dtype.kind != 'f' or np.isfinite(array).all(),
                      f'array {key!r} holds NaN or infinite values')
    return arrays, check


def _load_forest_entry(path, entry, where, available_sensors, manifest_check, budget):
    """
    Return (spec, feature_min, feature_max, forest, file check) of one forest's entry.

    The entry names its ``.npz`` in the bundle, its SHA-256, its feature spec (whose
    sensors the robot must have) and its features' training range, which the file must
    repeat; the forest must take exactly the spec's features.
    """
    manifest_check.require(isinstance(entry, dict), f'{where} must be an object')
    file_name = manifest_check.get(entry, 'file', str, where)
    manifest_check.require(Path(file_name).name == file_name and file_name.endswith('.npz'),
                           f'{where}.file {file_name!r} must be a .npz name in the bundle')
    try:
        spec = FeatureSpec.from_dict(manifest_check.get(entry, 'features', dict, where))
    except (TypeError, ValueError) as error:
        manifest_check.fail(f'{where}.features: {error}')
    missing = [name for name in spec.sensors if name not in available_sensors]
    manifest_check.require(not missing, f'{where} needs sensor(s) {missing} that the robot '
                                        f'does not have (available: {list(available_sensors)})')
    feature_min = _float_list(manifest_check, entry, 'feature_min', spec.n_features, where)
    feature_max = _float_list(manifest_check, entry, 'feature_max', spec.n_features, where)
    arrays, check = _load_npz(path / file_name, manifest_check.get(entry, 'sha256', str, where),
                              budget)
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
    return spec, feature_min, feature_max, forest, check


def _require_leaves_within(check, forest, low, high, unit):
    """Fail unless every leaf value of ``forest`` lies in [low, high] (``unit``)."""
    nodes = np.arange(forest.n_nodes)
    leaves = forest.value[(forest.left == nodes) & (forest.right == nodes)]
    slack = 1e-9 * max(1.0, high - low)
    outside = (leaves < low - slack) | (leaves > high + slack)
    check.require(not outside.any(),
                  f'{int(outside.sum())} leaf value(s) outside the state range '
                  f'[{low}, {high}] {unit}, e.g. {leaves[outside][:1].tolist()}')


def _load_state(path, state, entry, available_sensors, manifest_check, budget):
    where = f'states.{state}'
    manifest_check.require(isinstance(entry, dict), f'{where} must be an object')
    unit = manifest_check.get(entry, 'unit', str, where)
    manifest_check.require(unit == STATE_SPECS[state].unit,
                           f'{where}.unit is {unit!r}, but {state} is in '
                           f'{STATE_SPECS[state].unit!r}')
    state_min = manifest_check.get(entry, 'state_min', (int, float), where)
    state_max = manifest_check.get(entry, 'state_max', (int, float), where)
    low, high = PLAUSIBLE_STATE_RANGE[unit]
    manifest_check.require(math.isfinite(state_min) and math.isfinite(state_max)
                           and low <= state_min <= state_max <= high,
                           f'{where}: bad state range [{state_min}, {state_max}] (must lie in '
                           f'[{low}, {high}] {unit})')
    for key in ('metrics', 'hyperparameters', 'selection', 'dataset'):
        if key in entry:
            manifest_check.get(entry, key, dict, where)
    if 'description' in entry:
        manifest_check.get(entry, 'description', str, where)
    uncertainty, uncertainty_fit = UNCALIBRATED, {}
    if 'uncertainty' in entry:
        uncertainty_fit = manifest_check.get(entry, 'uncertainty', dict, where)
        try:
            uncertainty = StdCalibration.from_dict(uncertainty_fit)
        except (KeyError, TypeError, ValueError) as error:
            manifest_check.fail(f'{where}.uncertainty: needs std_scale > 0 and std_floor >= 0 '
                                f'({error})')
        span = PLAUSIBLE_STATE_RANGE[unit][1] - PLAUSIBLE_STATE_RANGE[unit][0]
        manifest_check.require(uncertainty.floor <= span and uncertainty.scale <= 1e6,
                               f'{where}.uncertainty: std_floor {uncertainty.floor} {unit} or '
                               f'std_scale {uncertainty.scale} is implausibly large')
    spec, feature_min, feature_max, forest, check = _load_forest_entry(
        path, entry, where, available_sensors, manifest_check, budget)
    # A leaf is a mean of training targets: outside their range it is no estimate.
    _require_leaves_within(check, forest, state_min, state_max, unit)
    return StateModel(
        state=state, unit=unit, features=spec, forest=forest, feature_min=feature_min,
        feature_max=feature_max, state_min=float(state_min), state_max=float(state_max),
        metrics=entry.get('metrics', {}), hyperparameters=entry.get('hyperparameters', {}),
        selection=entry.get('selection', {}), dataset=entry.get('dataset', {}),
        description=entry.get('description', ''), uncertainty=uncertainty,
        uncertainty_fit=uncertainty_fit)


def _load_gate(path, state, entry, expert_names, available_sensors, manifest_check, budget):
    where = f'gates.{state}'
    manifest_check.require(isinstance(entry, dict), f'{where} must be an object')
    order = manifest_check.get(entry, 'experts', list, where)
    manifest_check.require(sorted(order) == sorted(expert_names) and len(order) == 2,
                           f'{where}.experts must name the two experts {sorted(expert_names)} '
                           f'(the one at gate value 1 first), got {order}')
    threshold = manifest_check.get(entry, 'threshold', (int, float), where)
    manifest_check.require(0 < threshold < 1, f'{where}.threshold {threshold} must lie in (0, 1)')
    fallback = manifest_check.get(entry, 'fallback', str, where)
    manifest_check.require(fallback in order, f'{where}.fallback {fallback!r} is not an expert')
    for key in ('metrics', 'dataset', 'hyperparameters', 'hold_s'):
        if key in entry:
            manifest_check.get(entry, key, dict, where)
    hold_s = entry.get('hold_s', {})
    for name, seconds in hold_s.items():
        manifest_check.require(
            name in order and isinstance(seconds, (int, float)) and not isinstance(seconds, bool)
            and math.isfinite(seconds) and seconds >= 0,
            f'{where}.hold_s must map experts to seconds >= 0, got {name!r}: {seconds!r}')
    spec, feature_min, feature_max, forest, check = _load_forest_entry(
        path, entry, where, available_sensors, manifest_check, budget)
    _require_leaves_within(check, forest, 0.0, 1.0, '(a share)')
    return ExpertGate(features=spec, forest=forest, feature_min=feature_min,
                      feature_max=feature_max, experts=tuple(order), fallback=fallback,
                      threshold=float(threshold), metrics=entry.get('metrics', {}),
                      dataset=entry.get('dataset', {}),
                      hyperparameters=entry.get('hyperparameters', {}),
                      hold_s={name: float(seconds) for name, seconds in hold_s.items()})


def _load_mixture(path, manifest, pretreatment, check, states, available_sensors):
    """Load a mixture bundle: its two expert bundles (sub-folders) and a gate per state."""
    entries = check.get(manifest, 'experts', dict, 'manifest')
    check.require(len(entries) == 2, f'a mixture has exactly two experts, this one names '
                                     f'{sorted(entries)}')
    experts = {}
    for name, entry in entries.items():
        where = f'experts.{name}'
        directory = check.get(entry, 'directory', str, where)
        check.require(Path(directory).name == directory and directory not in ('', '.', '..'),
                      f'{where}.directory {directory!r} must be a folder name in the bundle')
        expert = load_bundle(path / directory, states, available_sensors, mixture=False)
        check.require(expert.pretreatment == pretreatment,
                      f'{where}: its pretreatment {expert.pretreatment.to_dict()} differs from '
                      "the mixture's; the estimator runs one pretreatment for both")
        experts[name] = expert
    first, second = experts.values()
    check.require(tuple(first.models) == tuple(second.models),
                  f'the experts estimate different states: {list(first.models)} and '
                  f'{list(second.models)}')
    check.require(manifest['simulated'] == any(e.simulated for e in experts.values()),
                  'simulated must be true exactly when an expert was trained on simulated data')
    entries = check.get(manifest, 'gates', dict, 'manifest')
    missing = [state for state in first.models if state not in entries]
    check.require(not missing, f'no gate for state(s) {missing}')
    budget, loaded, gates = [MAX_BUNDLE_ARRAY_BYTES], {}, {}
    for state in first.models:
        # States whose entries are the same share one gate (one file, one forest).
        key = json.dumps({k: v for k, v in entries[state].items() if k != 'description'}
                         if isinstance(entries[state], dict) else None, sort_keys=True)
        if key not in loaded:
            loaded[key] = _load_gate(path, state, entries[state], tuple(experts),
                                     tuple(available_sensors), check, budget)
        gates[state] = loaded[key]
    models = {state: GatedModel(state=state, unit=model.unit,
                                experts={name: e.models[state] for name, e in experts.items()},
                                gate=gates[state])
              for state, model in first.models.items()}
    return ModelBundle(path=path, manifest=manifest, pretreatment=pretreatment, models=models,
                       simulated=manifest['simulated'], experts=experts)


def load_bundle(path, states=None, available_sensors=SENSORS, mixture=True):
    """
    Load and check the bundle in directory ``path``.

    ``states`` limits loading to those states (each must be in the bundle; default: all
    the bundle has); ``available_sensors`` are the sensors the robot has, and a model
    needing another one is refused. A mixture bundle (``estimation.mixture``) gives
    :class:`GatedModel` s in ``models`` and its experts' bundles in ``experts``; with
    ``mixture=False`` one is refused (an expert, or what calibrates or re-sizes a
    bundle's forests, needs a plain one). Raises
    :class:`BundleError` on any problem.
    """
    path = Path(path)
    manifest, pretreatment, check = _read_manifest(path)
    if 'experts' in manifest:
        folders = [entry.get('directory') for entry in manifest['experts'].values()
                   if isinstance(entry, dict)] if isinstance(manifest['experts'], dict) else []
        check.require(mixture, f'is a mixture bundle (two experts and a gate); here a plain '
                               f"bundle is needed: use one of its experts' folders {folders}")
        return _load_mixture(path, manifest, pretreatment, check, states, available_sensors)
    check.get(manifest, 'states', dict, 'manifest')
    entries = manifest['states']
    unknown = sorted(set(entries) - set(STATES))
    check.require(not unknown, f'unknown state(s) {unknown}; known: {list(STATES)}')
    wanted = [state for state in STATES if state in entries] if states is None else list(states)
    check.require(wanted, 'the bundle holds no state model')
    for state in wanted:
        check.require(state in entries, f'no model for state {state!r}; the bundle has '
                                        f'{sorted(entries, key=STATES.index)}')
    budget = [MAX_BUNDLE_ARRAY_BYTES]
    models = {state: _load_state(path, state, entries[state], tuple(available_sensors), check,
                                 budget)
              for state in wanted}
    return ModelBundle(path=path, manifest=manifest, pretreatment=pretreatment,
                       models=models, simulated=manifest['simulated'])
