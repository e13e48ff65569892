"""Crafted and careless bundles (issue 19): caps, members, links, depth, ranges, checksums."""

import io
import json
import os
import zipfile

from lateral_line_estimator.estimation import bundle as bundle_module
from lateral_line_estimator.estimation.bundle import BundleError, load_bundle
from lateral_line_estimator.estimation.pretreatment import PretreatmentSettings
from lateral_line_estimator.offline.bundle_writer import write_bundle, write_manifest_checksum
import numpy as np
import pytest
from test_bundle import (read_manifest, replace_npz, set_file_bytes, small_model, SPECS,
                         write_manifest)


@pytest.fixture
def bundle_dir(tmp_path):
    models = {state: small_model(state, spec)[0] for state, spec in SPECS.items()}
    path = tmp_path / 'bundle'
    write_bundle(path, models, PretreatmentSettings(tare_samples=50),
                 {'directory': 'synthetic', 'simulated': True})
    return path


def refused(path, pattern):
    """Assert loading fails with one line naming a file and matching ``pattern``."""
    with pytest.raises(BundleError, match=pattern) as caught:
        load_bundle(path)
    message = str(caught.value)
    assert '\n' not in message and str(path) in message
    return message


def npz_with(bundle_dir, state, extra):
    """Rewrite ``state``'s npz with ``extra`` {member name: bytes} added; fix checksums."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(bundle_dir / f'{state}.npz') as source, \
            zipfile.ZipFile(buffer, 'w') as target:
        for info in source.infolist():
            if info.filename not in extra:
                target.writestr(info.filename, source.read(info))
        for name, data in extra.items():
            target.writestr(name, data)
    set_file_bytes(bundle_dir, state, buffer.getvalue())
    write_manifest_checksum(bundle_dir)


def npy_header_only(shape):
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buffer, {'descr': '<f8', 'fortran_order': False, 'shape': shape})
    return buffer.getvalue() + b'\0' * 64


def test_a_member_declaring_a_huge_shape_is_refused_before_allocation(bundle_dir):
    npz_with(bundle_dir, 'alpha', {'feature_min.npy': npy_header_only((10 ** 15,))})
    refused(bundle_dir, r"alpha\.npz: array 'feature_min' declares shape \(1000000000000000,\)")


def test_an_unexpected_member_is_never_read(bundle_dir):
    npz_with(bundle_dir, 'alpha', {'extra.npy': npy_header_only((10,))})
    refused(bundle_dir, r"alpha\.npz: unexpected member 'extra\.npy'")


def test_symbolic_links_and_devices_are_refused(bundle_dir):
    (bundle_dir / 'alpha.npz').unlink()
    os.symlink('/dev/zero', bundle_dir / 'alpha.npz')
    refused(bundle_dir, r'alpha\.npz: is a symbolic link')
    manifest = bundle_dir / 'manifest.json'
    target = bundle_dir.parent / 'elsewhere.json'
    manifest.rename(target)
    os.symlink(target, manifest)
    refused(bundle_dir, r'manifest\.json: is a symbolic link')


def test_size_caps_per_file_and_per_bundle(bundle_dir, monkeypatch):
    size = (bundle_dir / 'A.npz').stat().st_size  # A loads first
    monkeypatch.setattr(bundle_module, 'MAX_STATE_FILE_BYTES', size - 1)
    refused(bundle_dir, rf'A\.npz: {size} bytes, more than the {size - 1} allowed')
    monkeypatch.undo()
    monkeypatch.setattr(bundle_module, 'MAX_BUNDLE_ARRAY_BYTES', 2_000)
    refused(bundle_dir, r'\.npz: its arrays unpack to \d+ bytes, more than the \d+ left')
    monkeypatch.undo()
    monkeypatch.setattr(bundle_module, 'MAX_MANIFEST_BYTES', 100)
    refused(bundle_dir, r'manifest\.json: \d+ bytes, more than the 100 allowed')


def test_a_deeply_nested_manifest_is_one_line(bundle_dir):
    (bundle_dir / 'manifest.json').write_text('[' * 100_000 + ']' * 100_000)
    write_manifest_checksum(bundle_dir)
    refused(bundle_dir, r'manifest\.json: nested deeper than the 32 levels')
    manifest = {'format': 'x', 'deep': {}}
    level = manifest['deep']
    for _ in range(40):
        level['next'] = {}
        level = level['next']
    write_manifest(bundle_dir, manifest)
    refused(bundle_dir, r'manifest\.json: nested deeper')


@pytest.mark.parametrize('change, pattern', [
    (lambda m: m['pretreatment'].update(rate_hz=1e9), r'rate_hz must be a number in \(0, 1000'),
    (lambda m: m['pretreatment'].update(tare_samples=10 ** 9), r'tare_samples must be an int'),
    (lambda m: m['pretreatment']['smoothing'].update(sigma_s=1e5), r'sigma_s must be a number'),
    (lambda m: m['pretreatment'].update(hydrostatic_compensation='no'),
     r'hydrostatic_compensation must be true or false'),
    (lambda m: m['pretreatment'].update(attitude_tau_s=True), r'attitude_tau_s must be'),
    (lambda m: m['states']['A']['features'].update(window_s=1e9), r'window_s must be a number'),
    (lambda m: m['states']['A']['features'].update(sensors='P0'), r'sensors must be a list'),
    (lambda m: m['states']['A'].update(state_min=-1e100), r'bad state range'),
    (lambda m: m['states']['A'].update(metrics=[1]), r'states\.A\.metrics has the wrong type'),
    (lambda m: m.update(software='x'), r'manifest\.software has the wrong type'),
])
def test_manifest_fields_are_type_and_range_checked(bundle_dir, change, pattern):
    manifest = read_manifest(bundle_dir)
    change(manifest)
    write_manifest(bundle_dir, manifest)
    refused(bundle_dir, r'manifest\.json: .*' + pattern)


def test_leaf_values_outside_the_state_range_are_refused(bundle_dir):
    def poison(arrays):
        leaves = np.flatnonzero(arrays['forest_left'] == np.arange(len(arrays['forest_left'])))
        arrays['forest_value'][leaves[0]] = 1e100

    replace_npz(bundle_dir, 'alpha', poison)
    write_manifest_checksum(bundle_dir)
    refused(bundle_dir, r'alpha\.npz: 1 leaf value\(s\) outside the state range')


def test_the_manifest_checksum_is_recorded_and_checked(bundle_dir):
    recorded = (bundle_dir / 'manifest.sha256').read_text()
    assert recorded.endswith('  manifest.json\n') and len(recorded.split()[0]) == 64
    manifest = read_manifest(bundle_dir)
    manifest['simulated'] = False
    (bundle_dir / 'manifest.json').write_text(json.dumps(manifest))
    refused(bundle_dir, r'manifest\.json: checksum mismatch')
    (bundle_dir / 'manifest.sha256').unlink()
    refused(bundle_dir, r'manifest\.sha256: missing: the manifest has no checksum')


def test_write_bundle_refuses_a_non_empty_folder_unless_replacing(bundle_dir):
    models = {'alpha': small_model('alpha', SPECS['alpha'], seed=1)[0]}
    before = sorted(path.name for path in bundle_dir.iterdir())
    with pytest.raises(FileExistsError, match='not empty'):
        write_bundle(bundle_dir, models, PretreatmentSettings(), {'simulated': True})
    assert sorted(path.name for path in bundle_dir.iterdir()) == before
    assert list(load_bundle(bundle_dir).models) == ['A', 'alpha']
    write_bundle(bundle_dir, models, PretreatmentSettings(), {'simulated': True}, replace=True)
    assert list(load_bundle(bundle_dir).models) == ['alpha']
    assert [path.name for path in bundle_dir.parent.iterdir()] == ['bundle']


def test_a_failed_write_leaves_the_old_bundle_and_no_partial_folder(bundle_dir):
    models = {'alpha': small_model('alpha', SPECS['alpha'])[0], 'A': object()}
    with pytest.raises(AttributeError):
        write_bundle(bundle_dir, models, PretreatmentSettings(), {'simulated': True},
                     replace=True)
    assert list(load_bundle(bundle_dir).models) == ['A', 'alpha']
    assert [path.name for path in bundle_dir.parent.iterdir()] == ['bundle']
