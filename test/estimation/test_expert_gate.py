"""``ExpertGate.choose``: which expert a gate value picks, one frame or a batch."""

import dataclasses
import math

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.paths import default_models_dir
import numpy as np
import pytest

STUDY, JOINT = 0, 1


@pytest.fixture(scope='module')
def gate():
    """Return the shipped d gate with the study's expert first, the joint one second."""
    shipped = load_bundle(default_models_dir()).models['d'].gate
    assert shipped.experts == ('study', 'joint')
    return dataclasses.replace(shipped, threshold=0.35, fallback='joint')


@pytest.mark.parametrize('value, expected', [
    (0.0, JOINT), (0.3499, JOINT), (0.35, STUDY), (0.36, STUDY), (1.0, STUDY),
    (math.nan, JOINT), (math.inf, JOINT), (-math.inf, JOINT)])
def test_at_or_above_the_threshold_the_first_expert_answers_and_non_finite_falls_back(
        gate, value, expected):
    assert gate.choose_one(value) == expected
    assert gate.choose_one(np.float64(value)) == expected


def test_the_fallback_is_whichever_expert_the_gate_names(gate):
    study_fallback = dataclasses.replace(gate, fallback='study')
    assert study_fallback.choose_one(math.nan) == STUDY
    assert study_fallback.choose_one(0.1) == JOINT


def test_a_batch_gets_each_value_s_choice_in_its_own_shape(gate):
    values = np.array([[0.1, 0.35, math.nan], [0.9, -math.inf, 0.34]])
    chosen = gate.choose(values)
    assert chosen.shape == values.shape and chosen.dtype.kind == 'i'
    assert chosen.tolist() == [[JOINT, STUDY, JOINT], [STUDY, JOINT, JOINT]]
    assert gate.choose([]).shape == (0,)
