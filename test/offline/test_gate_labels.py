"""Gate windows and their labels: one gate per setting, or one per state by experiment."""

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.layout import off_nominal, SENSORS
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.gate_training import (balanced_weights, fit_gates,
                                                          gate_windows)
from lateral_line_estimator.offline.samples import pretreatment_of, recording_groups
from lateral_line_estimator.offline.training import ForestSettings
import numpy as np
import pytest

SMALL = ['--samples', '60', '--lead-in-s', '2', '--warmup-s', '3', '--recordings', '1',
         '--seed', '4']
SPEC = FeatureSpec('window', SENSORS, window_s=1.0)
TINY_FOREST = ForestSettings(5, max_leaf_nodes=32, algorithm='extra_trees', max_features=1.0)


@pytest.fixture(scope='module')
def settings(tmp_path_factory):
    """Return ({expert: [directory]}, pretreatment): the A and alpha sweeps, then joint."""
    root = tmp_path_factory.mktemp('gate_labels')
    for experiment in ('A', 'alpha'):
        assert cli.main(['simulate', '--experiment', experiment, '--out', str(root / 'study'),
                         *SMALL]) == 0
    assert cli.main(['simulate', '--experiment', 'joint', '--joint-recordings', '12',
                     '--out', str(root / 'joint'), *SMALL]) == 0
    pretreatment = pretreatment_of(read_dataset(root / 'study' / 'A.csv').metadata)
    return {'study': [root / 'study'], 'joint': [root / 'joint']}, pretreatment


@pytest.fixture(scope='module')
def windows(settings):
    data_dirs, pretreatment = settings
    return gate_windows(data_dirs, SPEC, pretreatment)


def test_the_setting_label_is_the_expert_a_window_came_from(windows):
    assert set(windows.experiment) == {'A', 'alpha', 'joint'}
    assert np.array_equal(windows.labels(), (windows.expert == 0).astype(float))
    assert np.array_equal(windows.expert == 1, windows.experiment == 'joint')


def test_a_states_label_counts_its_own_experiment_and_the_nominal_windows(windows, settings):
    data_dirs, _ = settings
    labels = windows.labels('alpha')
    assert (labels[windows.experiment == 'alpha'] == 1.0).all()
    assert (labels[windows.experiment == 'joint'] == 0.0).all()
    # Of the amplitude sweep, exactly the windows of its nominal recording (A 20 deg).
    amplitude = read_dataset(data_dirs['study'][0] / 'A.csv')
    nominal_groups = set(recording_groups(amplitude)[~off_nominal('A', amplitude.values)])
    assert len(nominal_groups) == 1
    in_sweep = windows.experiment == 'A'
    labelled = set(windows.groups[in_sweep & (labels == 1.0)])
    assert labelled == nominal_groups
    assert np.sum(in_sweep & (labels == 1.0)) == np.sum(in_sweep & windows.nominal) > 0
    # The windows straddling a join from the nominal value to another are not nominal.
    assert np.sum(in_sweep & windows.nominal) < np.sum(
        in_sweep & np.isin(windows.groups, list(nominal_groups)))


def test_balanced_weights_give_each_label_half(windows):
    labels = windows.labels('A')
    weights = balanced_weights(labels)
    assert weights[labels == 1.0].sum() == pytest.approx(0.5)
    assert weights[labels == 0.0].sum() == pytest.approx(0.5)
    assert weights[labels == 1.0][0] > weights[labels == 0.0][0]


def test_experiment_labels_give_each_state_its_own_balanced_gate(settings):
    data_dirs, pretreatment = settings
    shared = fit_gates(data_dirs, SPEC, pretreatment, TINY_FOREST, 'study',
                       states=('A', 'alpha'), cv_splits=0)
    assert shared['A'] is shared['alpha'] and 'balanced' not in shared['A'].metrics
    own = fit_gates(data_dirs, SPEC, pretreatment, TINY_FOREST, 'study', states=('A', 'alpha'),
                    labels='experiment', cv_splits=2)
    assert own['A'] is not own['alpha']
    assert own['A'].metrics['balanced'] is True
    # Fewer study windows are labelled for a state than for the whole setting.
    assert own['A'].metrics['rows']['study'] < shared['A'].metrics['rows']['study']
    assert own['A'].metrics['rows']['study'] + own['A'].metrics['rows']['joint'] == sum(
        shared['A'].metrics['rows'].values())
    routed = own['alpha'].metrics['grouped_cv']['routed_to_own_expert']
    assert set(routed) == {'study', 'joint'}


def test_experiment_labels_need_study_files_for_the_first_expert(settings):
    data_dirs, pretreatment = settings
    with pytest.raises(ValueError, match="need study files .* 'joint'"):
        fit_gates({'joint': data_dirs['joint'], 'study': data_dirs['study']}, SPEC,
                  pretreatment, TINY_FOREST, 'joint', labels='experiment', cv_splits=0)
    with pytest.raises(ValueError, match='choose one of'):
        fit_gates(data_dirs, SPEC, pretreatment, TINY_FOREST, 'study', labels='state')


def test_recordings_shorter_than_the_gate_window_are_refused_naming_the_expert(settings):
    data_dirs, pretreatment = settings
    with pytest.raises(ValueError, match="expert 'study' is longer than the gate window"):
        gate_windows(data_dirs, FeatureSpec('window', SENSORS, window_s=3.0), pretreatment)
