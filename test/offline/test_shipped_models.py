"""
The shipped bundles in models/: load, checksums match, accuracy as their manifests claim.

``models/`` is a mixture of ``models/study`` and ``models/joint`` under a gate per
state; each expert is checked against its own manifest, the mixture against them, and
the gates against the setting each state's estimate should come from.
"""

import hashlib
import json
import math
from pathlib import Path

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.estimator import OnlineEstimator
from lateral_line_estimator.layout import NOMINAL, STATES
from lateral_line_estimator.offline.estimator_bench import simulated_stream
import pytest

MODELS = Path(__file__).resolve().parents[2] / 'models'
#: The shipped gates' thresholds other than 0.2 (docs/formation.md, "Each gate's
#: threshold": there d and phi gain on the other states' sweeps, losing nothing on their own).
SHIPPED_THRESHOLDS = {'d': 0.5, 'phi': 0.35}


def evaluated_on_fresh_data(models_dir, data_dir, capsys, *simulate_options):
    """Simulate fresh data into ``data_dir`` and return ``evaluate --json``'s report."""
    assert cli.main(['simulate', '--imu', '--out', str(data_dir), '--seed', '2027',
                     *simulate_options]) == 0
    capsys.readouterr()
    assert cli.main(['evaluate', '--models', str(models_dir), '--data', str(data_dir),
                     '--json']) == 0
    return json.loads(capsys.readouterr().out)


def assert_near_the_grouped_cv(bundle, report, mae_factor):
    """Every state's R^2 within 0.1 of its grouped CV, its MAE within ``mae_factor`` of it."""
    assert set(report) == set(STATES)
    for state, metrics in report.items():
        claimed = bundle.models[state].metrics['grouped_cv']
        assert metrics['r2'] > claimed['r2'] - 0.1, state
        assert metrics['mae'] < mae_factor * claimed['mae'] + 1e-3, state


@pytest.fixture(scope='module')
def bundle():
    """Return the study expert, the bundle trained with one state varied at a time."""
    return load_bundle(MODELS / 'study')


@pytest.fixture(scope='module')
def default_bundle():
    return load_bundle(MODELS)


@pytest.fixture(scope='module')
def joint_bundle():
    return load_bundle(MODELS / 'joint')


def test_all_seven_states_load_and_are_labelled_simulated(bundle, default_bundle):
    assert tuple(bundle.models) == STATES
    assert bundle.simulated is True
    assert bundle.manifest['dataset']['pretreatment_json']['simulated'] is True
    assert tuple(default_bundle.models) == STATES and default_bundle.simulated is True
    for model in default_bundle.models.values():
        assert model.gate.experts == ('study', 'joint') and model.gate.fallback == 'study'
    assert default_bundle.pretreatment == bundle.pretreatment


def test_each_state_has_its_own_gate_that_keeps_its_own_experiment_with_the_study(
        default_bundle):
    gates = {state: model.gate for state, model in default_bundle.models.items()}
    assert len({id(gate) for gate in gates.values()}) == len(STATES)
    for state, gate in gates.items():
        assert gate.threshold == SHIPPED_THRESHOLDS.get(state, 0.2), state
        assert gate.metrics['balanced'] is True, state
        assert gate.hold_s == {}, state
        routed = gate.metrics['grouped_cv']['routed_to_own_expert']
        assert routed['study'] > 0.99, (state, routed)


@pytest.mark.parametrize('held, from_study', [
    ({}, set(STATES)),
    ({'alpha': math.radians(20.0)}, {'alpha'}),
    ({'A': math.radians(30.0)}, {'A'}),
    ({'phi': math.radians(-20.0)}, {'phi'}),
    ({'d': 0.015, 'A': math.radians(12.0), 'f': 0.6, 'phi': math.radians(15.0),
      'alpha': math.radians(25.0), 'beta': math.radians(6.0), 'gamma': math.radians(-15.0)},
     set()),
])
def test_the_study_answers_only_the_state_its_sweep_moves(default_bundle, held, from_study):
    """One state off nominal: the study's expert answers it, the joint one the rest."""
    frames, _ = simulated_stream(default_bundle, 10.0, NOMINAL.replace(**held), seed=11)
    estimator = OnlineEstimator(default_bundle)
    answered = {state: set() for state in STATES}
    for number, frame in enumerate(frames):
        estimator.update(frame)
        if number >= len(frames) - 100:
            for state in STATES:
                answered[state].add(estimator.experts[state])
    assert answered == {state: {'study' if state in from_study else 'joint'}
                        for state in STATES}


def test_checksums_and_size_budget():
    manifests = list(MODELS.rglob('manifest.json'))
    assert {path.parent for path in manifests} == {MODELS, MODELS / 'study', MODELS / 'joint',
                                                   MODELS / 'pressure_only'}
    for manifest_path in manifests:
        manifest = json.loads(manifest_path.read_text())
        entries = manifest.get('states') or manifest['gates']
        for state, entry in entries.items():
            data = (manifest_path.parent / entry['file']).read_bytes()
            assert hashlib.sha256(data).hexdigest() == entry['sha256'], (manifest_path, state)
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


@pytest.mark.slow
def test_accuracy_on_fresh_simulated_data_matches_the_manifest(bundle, tmp_path, capsys):
    """
    The study's five new recordings per grid value, another seed: near the grouped CV.

    Fewer recordings do not test the claim: with one per value, d's R^2 over its seven
    recordings ranged from 0.76 to 0.98 between three seeds, for the same models.
    """
    report = evaluated_on_fresh_data(MODELS / 'study', tmp_path, capsys, '--experiment', 'all',
                                     '--recordings', '5', '--samples', '250')
    assert_near_the_grouped_cv(bundle, report, mae_factor=2.0)
    # The default mixture hands the study's recordings to the study expert.
    assert cli.main(['evaluate', '--models', str(MODELS), '--data', str(tmp_path),
                     '--json']) == 0
    for state, metrics in json.loads(capsys.readouterr().out).items():
        assert metrics['experts']['study'] > 0.97, state
        assert metrics['r2'] > report[state]['r2'] - 0.02, state


def test_joint_bundle_is_trained_on_states_varying_together(bundle, joint_bundle):
    assert tuple(joint_bundle.models) == STATES and joint_bundle.simulated is True
    # Same pretreatment: the estimator's parameters serve either bundle unchanged.
    assert joint_bundle.pretreatment == bundle.pretreatment
    for state, model in joint_bundle.models.items():
        assert model.dataset['file'] == 'joint.csv', state
        assert model.dataset['recordings'] >= 1000, state


@pytest.mark.slow
def test_joint_bundle_accuracy_on_fresh_joint_data_matches_its_manifest(
        joint_bundle, tmp_path, capsys):
    """200 new joint recordings (another seed): near the bundle's grouped CV on joint.csv."""
    report = evaluated_on_fresh_data(MODELS / 'joint', tmp_path, capsys, '--experiment',
                                     'joint', '--joint-recordings', '200')
    assert_near_the_grouped_cv(joint_bundle, report, mae_factor=1.5)
    # Where the states vary together the study bundle fails and the joint one does not;
    # the default mixture does as well as the joint one.
    for models, check in ((MODELS / 'study', lambda state, metrics: metrics['r2'] < 0.0),
                          (MODELS, lambda state, metrics:
                           metrics['r2'] > report[state]['r2'] - 0.02)):
        assert cli.main(['evaluate', '--models', str(models), '--data', str(tmp_path),
                         '--json', '--states', 'A', 'f']) == 0
        for state, metrics in json.loads(capsys.readouterr().out).items():
            assert check(state, metrics), (models, state, metrics)
    for state in ('A', 'f'):
        assert report[state]['r2'] > 0.5, state
