"""The shipped bundle in models/: loads, checksums match, accuracy as its manifest claims."""

import hashlib
import json
from pathlib import Path

from lateral_line_estimator import cli
from lateral_line_estimator.bundle import load_bundle
from lateral_line_estimator.layout import STATES
import pytest

MODELS = Path(__file__).resolve().parent.parent / 'models'


@pytest.fixture(scope='module')
def bundle():
    return load_bundle(MODELS)


def test_all_seven_states_load_and_are_labelled_simulated(bundle):
    assert tuple(bundle.models) == STATES
    assert bundle.simulated is True
    assert bundle.manifest['dataset']['pretreatment_json']['simulated'] is True


def test_checksums_and_size_budget():
    manifest = json.loads((MODELS / 'manifest.json').read_text())
    for state, entry in manifest['states'].items():
        data = (MODELS / entry['file']).read_bytes()
        assert hashlib.sha256(data).hexdigest() == entry['sha256'], state
    total = sum(path.stat().st_size for path in MODELS.rglob('*') if path.is_file())
    assert total < 25e6


def test_roll_and_pitch_models_state_their_assumption_and_have_pressure_only_twins(bundle):
    for state in ('beta', 'gamma'):
        entry = bundle.manifest['states'][state]
        if bundle.models[state].features.uses_imu:
            assert 'leader stays level' in entry['assumptions'][0]
    pressure_only = load_bundle(MODELS / 'pressure_only')
    assert tuple(pressure_only.models) == ('beta', 'gamma')
    assert pressure_only.pretreatment == bundle.pretreatment
    for state, model in pressure_only.models.items():
        assert not model.features.uses_imu, state
        assert pressure_only.manifest['states'][state]['assumptions'] == []


def test_accuracy_on_fresh_simulated_data_matches_the_manifest(bundle, tmp_path, capsys):
    """
    The study's five new recordings per grid value, another seed: near the grouped CV.

    Fewer recordings do not test the claim: with one per value, d's R^2 over its seven
    recordings ranged from 0.76 to 0.98 between three seeds, for the same models.
    """
    assert cli.main(['simulate', '--experiment', 'all', '--imu', '--out', str(tmp_path),
                     '--seed', '2027', '--recordings', '5', '--samples', '250']) == 0
    capsys.readouterr()
    assert cli.main(['evaluate', '--models', str(MODELS), '--data', str(tmp_path),
                     '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == set(STATES)
    for state, metrics in report.items():
        claimed = bundle.models[state].metrics['grouped_cv']
        assert metrics['r2'] > claimed['r2'] - 0.1, state
        assert metrics['mae'] < 2.0 * claimed['mae'] + 1e-3, state
