"""
Writing a model bundle: the forests trained offline, as the robot's ``load_bundle`` reads them.

``estimation.bundle`` defines the format and loads it on the robot; writing belongs to
training, which records the software versions (scikit-learn among them) it ran with.
A bundle is written whole into a temporary folder beside its destination and renamed
into place, so no reader ever sees a half-written bundle and a failed run leaves the
old one as it was; an existing non-empty destination is replaced only when asked.
"""

import datetime
import io
import json
import os
from pathlib import Path
import platform
import shutil
import tempfile

from lateral_line_estimator import __version__
from lateral_line_estimator.estimation.bundle import (FOREST_PREFIX, FORMAT_NAME, FORMAT_VERSION,
                                                      MANIFEST_CHECKSUM_NAME, MANIFEST_NAME,
                                                      sha256_hex)
from lateral_line_estimator.layout import STATES
import numpy as np
import sklearn


def _software_versions():
    return {'lateral_line_estimator': __version__, 'scikit-learn': sklearn.__version__,
            'numpy': np.__version__, 'python': platform.python_version()}


def _state_entry(model, file_name, digest):
    return {
        'file': file_name,
        'sha256': digest,
        'unit': model.unit,
        'description': model.description,
        'features': model.features.to_dict(),
        'feature_names': list(model.features.names),
        'assumptions': list(model.features.assumptions),
        'feature_min': [float(v) for v in model.feature_min],
        'feature_max': [float(v) for v in model.feature_max],
        'state_min': float(model.state_min),
        'state_max': float(model.state_max),
        'forest': {'n_trees': int(model.forest.n_trees), 'n_nodes': int(model.forest.n_nodes),
                   'max_depth': int(model.forest.max_depth),
                   'n_features': int(model.forest.n_features)},
        'hyperparameters': model.hyperparameters,
        'selection': model.selection,
        'metrics': model.metrics,
        'dataset': model.dataset,
        'uncertainty': {**model.uncertainty_fit, **model.uncertainty.to_dict()},
    }


def write_manifest_checksum(path):
    """
    Write ``path/manifest.sha256``: the SHA-256 of ``path/manifest.json``, sha256sum style.

    ``sha256sum manifest.json > manifest.sha256`` in the bundle does the same.
    """
    path = Path(path)
    digest = sha256_hex((path / MANIFEST_NAME).read_bytes())
    (path / MANIFEST_CHECKSUM_NAME).write_text(f'{digest}  {MANIFEST_NAME}\n')


def check_destination(path, replace=False):
    """
    Raise ``FileExistsError`` if a bundle may not be written to ``path``.

    A file is never replaced; a non-empty directory only with ``replace``.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileExistsError(f'{path} exists and is not a directory')
    if path.is_dir() and any(path.iterdir()) and not replace:
        raise FileExistsError(f'{path} exists and is not empty: writing the bundle would '
                              'lose what it holds (choose another folder, or --force to '
                              'replace it whole)')


def write_bundle(path, models, pretreatment, dataset_info, replace=False):
    """
    Write ``models`` ({state: StateModel}) as a bundle in directory ``path``.

    ``pretreatment`` is the bundle's :class:`PretreatmentSettings`; ``dataset_info`` a
    JSON-able dict describing the training data, with a boolean ``simulated``. An
    existing non-empty ``path`` raises ``FileExistsError`` unless ``replace``; then it is
    replaced whole (its other states are not kept). Returns the manifest written.
    """
    if not isinstance(dataset_info.get('simulated'), bool):
        raise ValueError("dataset_info needs a boolean 'simulated'")
    unknown = sorted(set(models) - set(STATES))
    if unknown:
        raise ValueError(f'unknown state(s) {unknown}; known: {list(STATES)}')
    return _staged(path, replace,
                   lambda staging: _write_files(staging, models, pretreatment, dataset_info))


def _move_into_place(staging, path):
    """Rename the finished ``staging`` folder to ``path``, replacing what is there."""
    os.chmod(staging, 0o755)  # mkdtemp makes it private; a bundle is read by others
    if not path.exists():
        staging.rename(path)
        return
    old = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', suffix='.old', dir=path.parent))
    old.rmdir()
    path.rename(old)
    staging.rename(path)
    shutil.rmtree(old)


def _write_forest_file(path, file_name, model):
    """Write a model's forest and feature ranges as ``path/file_name``; return its SHA-256."""
    arrays = model.forest.to_arrays(prefix=FOREST_PREFIX)
    arrays['feature_min'] = np.asarray(model.feature_min, dtype=float)
    arrays['feature_max'] = np.asarray(model.feature_max, dtype=float)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    data = buffer.getvalue()
    (path / file_name).write_bytes(data)
    return sha256_hex(data)


def _manifest_head(simulated, pretreatment):
    return {
        'format': FORMAT_NAME,
        'format_version': FORMAT_VERSION,
        'created_utc': datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec='seconds'),
        'simulated': simulated,
        'software': _software_versions(),
        'pretreatment': pretreatment.to_dict(),
    }


def _write_manifest(path, manifest):
    (path / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + '\n')
    write_manifest_checksum(path)
    return manifest


def _write_files(path, models, pretreatment, dataset_info):
    states = {}
    for state in STATES:
        if state in models:
            file_name = f'{state}.npz'
            digest = _write_forest_file(path, file_name, models[state])
            states[state] = _state_entry(models[state], file_name, digest)
    return _write_manifest(path, {**_manifest_head(dataset_info['simulated'], pretreatment),
                                  'dataset': dataset_info, 'states': states})


def _staged(path, replace, write):
    """Run ``write(staging folder)`` and move the folder to ``path``; return its result."""
    path = Path(path)
    check_destination(path, replace)
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', suffix='.partial', dir=path.parent))
    try:
        result = write(staging)
        _move_into_place(staging, path)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return result


def _gate_share(state, gate):
    """Return what a gate's value is the share of, as its labels say (gate_training)."""
    first = gate.experts[0]
    if gate.metrics.get('labels') == 'experiment':
        return (f'weighted share of training windows like this one that came from the '
                f'experiment of {state} in the setting of {first} or from its nominal values')
    return f'share of training windows like this one that came from the setting of {first}'


def _gate_entry(state, gate, file_name, digest):
    spec = gate.features
    first, second = gate.experts
    return {
        'file': file_name, 'sha256': digest,
        'description': f'which expert answers for {state}: the {_gate_share(state, gate)}; '
                       f'>= threshold: {first}, else {second}',
        'experts': list(gate.experts), 'threshold': gate.threshold, 'fallback': gate.fallback,
        'features': spec.to_dict(), 'feature_names': list(spec.names),
        'feature_min': [float(v) for v in gate.feature_min],
        'feature_max': [float(v) for v in gate.feature_max],
        'forest': {'n_trees': int(gate.forest.n_trees), 'n_nodes': int(gate.forest.n_nodes),
                   'max_depth': int(gate.forest.max_depth),
                   'n_features': int(gate.forest.n_features)},
        'hold_s': gate.hold_s, 'hyperparameters': gate.hyperparameters,
        'metrics': gate.metrics, 'dataset': gate.dataset}


def write_mixture_bundle(path, experts, gates, replace=False):
    """
    Write a mixture bundle in ``path``: the expert bundles copied in and a gate per state.

    ``experts`` is ``{name: loaded plain ModelBundle}`` (each copied whole, byte for
    byte, into ``path/<name>``); ``gates`` ``{state: ExpertGate}``
    (``estimation.mixture``), one for every state of the experts, whose ``experts`` order
    they must match. A gate serving every state is written once as ``gate.npz``, else
    each as ``gate_<state>.npz``. The experts must share one pretreatment. Returns the
    manifest.
    """
    first, second = experts.values()
    if first.pretreatment != second.pretreatment:
        raise ValueError(f'the experts {first.path} and {second.path} have different '
                         'pretreatments; the estimator runs one for both')
    if set(gates) != set(first.models):
        raise ValueError(f'gates for {sorted(gates)}, but the experts estimate '
                         f'{list(first.models)}')
    for state, gate in gates.items():
        if tuple(experts) != tuple(gate.experts):
            raise ValueError(f'experts {list(experts)} do not match the order of the {state} '
                             f'gate, {list(gate.experts)}')

    def write(staging):
        for name, expert in experts.items():
            shutil.copytree(expert.path, staging / name)
        shared = len({id(gate) for gate in gates.values()}) == 1
        entries, written = {}, {}
        for state in first.models:
            gate = gates[state]
            if id(gate) not in written:
                file_name = 'gate.npz' if shared else f'gate_{state}.npz'
                written[id(gate)] = file_name, _write_forest_file(staging, file_name, gate)
            entries[state] = _gate_entry(state, gate, *written[id(gate)])
        return _write_manifest(staging, {
            **_manifest_head(any(e.simulated for e in experts.values()), first.pretreatment),
            'experts': {name: {'directory': name,
                               'dataset': expert.manifest.get('dataset', {}).get('directory')}
                        for name, expert in experts.items()},
            'gates': entries})
    return _staged(path, replace, write)
