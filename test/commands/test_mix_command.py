"""``lateral-line mix``: two expert bundles under a learned gate, offline and in the estimator."""

import dataclasses
import hashlib
import json
import shutil

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.bundle import BundleError, load_bundle
from lateral_line_estimator.estimation.estimator import OnlineEstimator
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.layout import NOMINAL
from lateral_line_estimator.offline.bundle_writer import write_bundle, write_manifest_checksum
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.estimator_bench import simulated_frames
from lateral_line_estimator.offline.metrics import evaluate_model
from lateral_line_estimator.offline.samples import pretreatment_of
from lateral_line_estimator.offline.training import ForestSettings, train_state_model
from lateral_line_estimator.sim import FlumeSimulator
import numpy as np
import pytest

SMALL = ['--samples', '100', '--lead-in-s', '2', '--warmup-s', '3', '--imu']
#: Both experts read three sensors; the gate reads all nine, so PL3 is the gate's alone.
EXPERT_SPEC = FeatureSpec('window', ('P0', 'PL1', 'PR1'), window_s=1.0)
#: A formation-like state: every state away from its nominal value.
FORMATION = NOMINAL.replace(d=0.03, A=np.radians(12.0), f=0.6, phi=np.radians(15.0),
                            alpha=np.radians(25.0), beta=np.radians(6.0),
                            gamma=np.radians(-15.0))


def simulate(out, *options):
    assert cli.main(['simulate', '--out', str(out), *SMALL, *options]) == 0


def expert(data_dir, file_name, out):
    """Train a small alpha bundle on one file of ``data_dir`` into ``out``."""
    dataset = read_dataset(data_dir / file_name)
    model = train_state_model(dataset, 'alpha', EXPERT_SPEC,
                              ForestSettings(10, max_leaf_nodes=128), cv_splits=0)
    write_bundle(out, {'alpha': model}, pretreatment_of(dataset.metadata),
                 {'directory': data_dir.name, 'simulated': True})
    return out


@pytest.fixture(scope='module')
def mixture(tmp_path_factory):
    """Return (mixture dir, study expert dir, joint expert dir, fresh study, fresh joint)."""
    root = tmp_path_factory.mktemp('mix')
    # Seed 1 trains the experts and the gate, seed 2 judges.
    for name, seed, recordings in (('', '1', ('--recordings', '5', '--joint-recordings', '60')),
                                   ('_fresh', '2', ('--recordings', '2',
                                                    '--joint-recordings', '30'))):
        simulate(root / f'study{name}', '--experiment', 'alpha', '--seed', seed, *recordings)
        simulate(root / f'joint{name}', '--experiment', 'joint', '--seed', seed, *recordings)
    study = expert(root / 'study', 'alpha.csv', root / 'study_bundle')
    joint = expert(root / 'joint', 'joint.csv', root / 'joint_bundle')
    assert cli.main(['mix', '--expert', f'study={study}', '--expert', f'joint={joint}',
                     '--data', f'study={root / "study"}', '--data', f'joint={root / "joint"}',
                     '--out', str(root / 'mixed'), '--window-s', '1', '--n-estimators', '10',
                     '--cv-splits', '2']) == 0
    return root / 'mixed', study, joint, root / 'study_fresh', root / 'joint_fresh'


def test_mix_copies_the_experts_and_writes_a_gate_that_tells_the_settings_apart(mixture):
    mixed, study, joint, _, _ = mixture
    bundle = load_bundle(mixed)
    gate = bundle.models['alpha'].gate
    assert gate.experts == ('study', 'joint') and gate.fallback == 'study'
    for name, source in (('study', study), ('joint', joint)):
        for path in source.iterdir():
            assert (mixed / name / path.name).read_bytes() == path.read_bytes()
    routed = gate.metrics['grouped_cv']['routed_to_own_expert']
    assert routed['study'] > 0.9 and routed['joint'] > 0.9, routed
    # Windows straddling a step count too: more windows than the recordings' own.
    assert gate.metrics['rows']['study'] > 95 * 50
    assert list(bundle.models) == ['alpha']
    assert bundle.models['alpha'].experts['joint'] is bundle.experts['joint'].models['alpha']


def evaluated(models, data, capsys):
    assert cli.main(['evaluate', '--models', str(models), '--data', str(data), '--json']) == 0
    return json.loads(capsys.readouterr().out)['alpha']


def test_evaluate_lets_each_setting_be_answered_by_its_own_expert(mixture, capsys):
    mixed, study, joint, study_fresh, joint_fresh = mixture
    on_joint = evaluated(mixed, joint_fresh, capsys)
    assert on_joint['experts']['joint'] > 0.9, on_joint['experts']
    study_on_joint = evaluated(study, joint_fresh, capsys)
    assert on_joint['r2'] > study_on_joint['r2']
    on_study = evaluated(mixed, study_fresh, capsys)
    assert on_study['experts']['study'] > 0.9, on_study['experts']
    assert on_study['r2'] > evaluated(joint, study_fresh, capsys)['r2']
    assert 0 <= on_study['coverage_1std'] <= on_study['coverage_2std'] <= 1


def test_in_range_judges_the_expert_that_answered_each_row(mixture):
    mixed, _, _, _, joint_fresh = mixture
    model = load_bundle(mixed).models['alpha']
    dataset = read_dataset(joint_fresh / 'joint.csv')

    def in_range_with_narrowed(name):
        # A span of zero: every row that expert answers leaves its range.
        expert_model = model.experts[name]
        narrowed = dataclasses.replace(expert_model, feature_max=expert_model.feature_min)
        experts = {**model.experts, name: narrowed}
        metrics = evaluate_model(dataclasses.replace(model, experts=experts), dataset, 50.0)
        return metrics['experts'], metrics['in_range']

    experts, unchanged = in_range_with_narrowed('study')
    assert experts['joint'] > 0.9 and unchanged > 0.9
    assert in_range_with_narrowed('joint')[1] <= 1.0 - experts['joint'] + 1e-12


def formation_frames(bundle, seconds=6.0, seed=5):
    """Return frames: the tare's still water, then ``seconds`` of the FORMATION state."""
    settings = bundle.pretreatment
    simulator = FlumeSimulator(rate_hz=settings.rate_hz, seed=seed)
    still = simulator.advance(settings.tare_samples, FORMATION, flow_on=False)
    flowing = simulator.advance(int(seconds * settings.rate_hz), FORMATION)
    return simulated_frames(type(still).concatenate([still, flowing]), settings.rate_hz)


def alpha_values(models_dir, frames):
    """Return alpha per frame (aggregation off) and the expert that gave it ('' for none)."""
    estimator = OnlineEstimator(load_bundle(models_dir), aggregation='none')
    values, experts = [], []
    for frame in frames:
        values.append(estimator.update(frame).estimates['alpha'].value)
        experts.append(estimator.experts['alpha'] or '')
    return np.array(values), np.array(experts)


def test_the_estimator_publishes_the_chosen_experts_estimate(mixture):
    mixed, study, joint, _, _ = mixture
    frames = formation_frames(load_bundle(mixed))
    (ours, chosen), (from_study, _), (from_joint, _) = (alpha_values(path, frames)
                                                        for path in (mixed, study, joint))
    valid = np.isfinite(ours)
    assert valid.sum() > 100
    # Each estimate is the chosen expert's, unblended.
    for name, theirs in (('study', from_study), ('joint', from_joint)):
        rows = valid & (chosen == name)
        np.testing.assert_allclose(ours[rows], theirs[rows])
    assert set(chosen[valid]) <= {'study', 'joint'}
    # Nothing is published before the gate can choose.
    assert np.flatnonzero(valid)[0] >= np.flatnonzero(np.isfinite(from_study))[0]
    assert set(chosen[:np.flatnonzero(valid)[0]]) <= {''}


def test_a_sensor_only_the_gate_reads_lost_hands_the_frame_to_the_fallback_expert(mixture):
    mixed, study, _, _, _ = mixture
    frames = formation_frames(load_bundle(mixed))
    for frame in frames:
        frame.pressure_pa[3] = np.nan  # PL3
    (ours, chosen), (from_study, _) = alpha_values(mixed, frames), alpha_values(study, frames)
    assert np.isfinite(ours).sum() > 100
    assert set(chosen[np.isfinite(ours)]) == {'study'}
    np.testing.assert_array_equal(np.isfinite(ours), np.isfinite(from_study))
    np.testing.assert_allclose(ours[np.isfinite(ours)], from_study[np.isfinite(from_study)])


def formation_then_nominal_frames(bundle, seconds=(6.0, 8.0), seed=6):
    """Return frames: still water for the tare, FORMATION, then every state nominal."""
    settings = bundle.pretreatment
    simulator = FlumeSimulator(rate_hz=settings.rate_hz, seed=seed)
    parts = [simulator.advance(settings.tare_samples, FORMATION, flow_on=False)]
    for state, duration_s in zip((FORMATION, NOMINAL), seconds):
        parts.append(simulator.advance(int(duration_s * settings.rate_hz), state))
    return simulated_frames(type(parts[0]).concatenate(parts), settings.rate_hz)


def test_a_hold_time_keeps_the_joint_expert_answering_after_the_gate_turns(mixture, tmp_path):
    mixed, study, joint, _, _ = mixture
    held = edited_copy(mixed, tmp_path, lambda m: m['gates']['alpha'].update(
        hold_s={'joint': 2.0}))
    assert load_bundle(held).models['alpha'].gate.hold_s == {'joint': 2.0}
    frames = formation_then_nominal_frames(load_bundle(mixed))
    (_, free), (values, kept), (from_joint, _), (from_study, _) = (
        alpha_values(path, frames) for path in (mixed, held, joint, study))
    rate_hz = load_bundle(mixed).pretreatment.rate_hz
    # Where the gate alone picks joint, the held mixture does too.
    assert (kept[free == 'joint'] == 'joint').all()
    # After the last joint frame of the free mixture, joint answers 2 s more when held.
    last_joint = np.flatnonzero(free == 'joint')[-1]
    assert (free[last_joint + 1:] == 'study').all()
    assert (kept[last_joint + 1:last_joint + 1 + int(2.0 * rate_hz)] == 'joint').all()
    assert kept[-1] == 'study'
    # Each expert's answers are its own bundle's, also on the frames where the gate turns
    # to it (the estimator forms an expert's features only once the gate has chosen it).
    rows = kept == 'joint'
    np.testing.assert_allclose(values[rows], from_joint[rows])
    rows = kept == 'study'
    assert rows[last_joint + 1:].sum() > 0
    np.testing.assert_allclose(values[rows], from_study[rows])


def test_mix_writes_the_hold_times_it_is_given(mixture, tmp_path, capsys):
    _, study, joint, study_fresh, joint_fresh = mixture
    arguments = ['mix', '--expert', f'study={study}', '--expert', f'joint={joint}',
                 '--data', f'study={study_fresh}', '--data', f'joint={joint_fresh}',
                 '--window-s', '1', '--n-estimators', '5', '--cv-splits', '0']
    for bad in ('other=1', 'joint=-2', 'joint=soon'):
        assert cli.main(arguments + ['--hold-s', bad, '--out', str(tmp_path / 'bad')]) == 1
        assert '--hold-s takes NAME=SECONDS' in capsys.readouterr().err
    assert not (tmp_path / 'bad').exists()
    assert cli.main(arguments + ['--hold-s', 'joint=2.5', '--out', str(tmp_path / 'held')]) == 0
    assert load_bundle(tmp_path / 'held').models['alpha'].gate.hold_s == {'joint': 2.5}


def test_mix_writes_experiment_gates_with_their_threshold(mixture, tmp_path, capsys):
    _, study, joint, study_fresh, joint_fresh = mixture
    arguments = ['mix', '--expert', f'study={study}', '--expert', f'joint={joint}',
                 '--data', f'study={study_fresh}', '--data', f'joint={joint_fresh}',
                 '--window-s', '1', '--n-estimators', '5', '--cv-splits', '2',
                 '--gate-labels', 'experiment']
    assert cli.main(arguments + ['--threshold', '0.3', '--out', str(tmp_path / 'own')]) == 0
    assert 'gate: study:' in capsys.readouterr().out
    gate = load_bundle(tmp_path / 'own').models['alpha'].gate
    assert gate.threshold == 0.3 and gate.metrics['balanced'] is True
    assert gate.metrics['labels'] == 'experiment'
    entry = json.loads((tmp_path / 'own' / 'manifest.json').read_text())['gates']['alpha']
    assert 'came from the experiment of alpha in the setting of study' in entry['description']
    assert set(gate.metrics['grouped_cv']['routed_to_own_expert']) == {'study', 'joint'}
    assert cli.main(arguments + ['--threshold', '1', '--out', str(tmp_path / 'bad')]) == 1
    assert 'must lie in (0, 1)' in capsys.readouterr().err
    # A state's own threshold wins over the one for every gate, in either order.
    assert cli.main(arguments + ['--cv-splits', '0', '--threshold', 'alpha=0.4', '--threshold',
                                 '0.3', '--out', str(tmp_path / 'per_state')]) == 0
    assert load_bundle(tmp_path / 'per_state').models['alpha'].gate.threshold == 0.4
    for bad, message in ((['--threshold', 'd=0.4'], "STATE one of ['alpha']"),
                         (['--threshold', 'alpha=high'], 'T a number'),
                         (['--threshold', 'alpha=0'], 'for alpha: it must lie in (0, 1)'),
                         (['--threshold', 'alpha=0.4', '--gate-labels', 'setting'],
                          "a threshold per state needs gate labels 'experiment'")):
        assert cli.main(arguments + bad + ['--out', str(tmp_path / 'bad')]) == 1
        assert message in capsys.readouterr().err, bad
    swapped = ['mix', '--expert', f'joint={joint}', '--expert', f'study={study}',
               '--data', f'joint={joint_fresh}', '--data', f'study={study_fresh}',
               '--gate-labels', 'experiment', '--out', str(tmp_path / 'bad')]
    assert cli.main(swapped) == 1
    assert "need study files (<state>.csv) for the first expert, 'joint'" in (
        capsys.readouterr().err)
    assert not (tmp_path / 'bad').exists()


def edited_copy(mixed, tmp_path, edit, path='manifest.json'):
    """Return a copy of the mixture whose file ``path`` (JSON) ``edit`` changed in place."""
    copy = tmp_path / 'copy'
    shutil.copytree(mixed, copy)
    manifest = json.loads((copy / path).read_text())
    edit(manifest)
    (copy / path).write_text(json.dumps(manifest))
    write_manifest_checksum((copy / path).parent)
    return copy


@pytest.mark.parametrize('edit, problem', [
    (lambda m: m['experts'].pop('joint'), 'exactly two experts'),
    (lambda m: m['experts']['joint'].update(directory='../joint'), 'folder name in the bundle'),
    (lambda m: m['gates'].pop('alpha'), 'no gate for state'),
    (lambda m: m['gates']['alpha'].update(experts=['study', 'other']),
     'must name the two experts'),
    (lambda m: m['gates']['alpha'].update(threshold=1.5), 'must lie in (0, 1)'),
    (lambda m: m['gates']['alpha'].update(fallback='other'), 'is not an expert'),
    (lambda m: m['gates']['alpha'].update(sha256='0' * 64), 'checksum mismatch'),
    (lambda m: m['gates']['alpha'].update(hold_s={'other': 1.0}), 'hold_s must map experts'),
    (lambda m: m['gates']['alpha'].update(hold_s={'joint': -1.0}), 'hold_s must map experts'),
    (lambda m: m.update(simulated=False), 'simulated must be true'),
])
def test_a_broken_mixture_manifest_is_refused_naming_the_problem(mixture, tmp_path, edit,
                                                                 problem):
    with pytest.raises(BundleError, match=problem.replace('(', r'\(').replace(')', r'\)')):
        load_bundle(edited_copy(mixture[0], tmp_path, edit))


def test_an_expert_with_another_pretreatment_is_refused(mixture, tmp_path):
    copy = edited_copy(mixture[0], tmp_path,
                       lambda m: m['pretreatment'].update(tare_samples=7), 'joint/manifest.json')
    with pytest.raises(BundleError, match='differs from the mixture'):
        load_bundle(copy)


def test_gate_leaves_must_be_shares(mixture, tmp_path):
    copy = tmp_path / 'copy'
    shutil.copytree(mixture[0], copy)
    with np.load(copy / 'gate.npz') as archive:
        arrays = dict(archive)
    arrays['forest_value'] = arrays['forest_value'] + 2.0
    np.savez_compressed(copy / 'gate.npz', **arrays)
    manifest = json.loads((copy / 'manifest.json').read_text())
    manifest['gates']['alpha']['sha256'] = hashlib.sha256(
        (copy / 'gate.npz').read_bytes()).hexdigest()
    (copy / 'manifest.json').write_text(json.dumps(manifest))
    write_manifest_checksum(copy)
    with pytest.raises(BundleError, match='gate.npz: .* leaf value'):
        load_bundle(copy)


def test_commands_that_rework_forests_refuse_a_mixture_and_name_its_experts(mixture, tmp_path,
                                                                            capsys):
    mixed, _, _, study_fresh, _ = mixture
    assert cli.main(['calibrate', '--models', str(mixed), '--data', str(study_fresh),
                     '--out', str(tmp_path / 'out')]) == 1
    error = capsys.readouterr().err
    assert 'is a mixture bundle' in error and "['study', 'joint']" in error
    with pytest.raises(BundleError, match='is a mixture bundle'):
        load_bundle(mixed, mixture=False)


def test_mix_refuses_bad_arguments_in_one_line(mixture, tmp_path, capsys):
    mixed, study, joint, study_fresh, _ = mixture
    assert cli.main(['mix', '--expert', f'study={study}', '--data', f'study={study_fresh}',
                     '--out', str(tmp_path / 'out')]) == 1
    assert 'give two --expert' in capsys.readouterr().err
    assert cli.main(['mix', '--expert', f'a={study}', '--expert', f'b={mixed}', '--data',
                     f'a={study_fresh}', '--data', f'b={study_fresh}',
                     '--out', str(tmp_path / 'out')]) == 1
    assert 'is a mixture bundle' in capsys.readouterr().err
