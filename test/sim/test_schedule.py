"""Schedules: helpers start in still water, YAML format, sample counts."""

import math

from lateral_line_estimator.layout import NOMINAL
from lateral_line_estimator.sim.schedule import Schedule, Segment
import pytest


def test_steady_starts_with_a_still_water_lead_in_at_the_posture():
    state = NOMINAL.replace(alpha=0.3, gamma=-0.2)
    schedule = Schedule.steady(state, 12.0, lead_in_s=3.0)
    assert schedule.segments == (Segment(3.0, state, flow_on=False), Segment(12.0, state))
    assert schedule.duration_s == 15.0
    assert Schedule.steady(state, 12.0).segments[0].duration_s == 5.0


def test_sweep_steps_one_state_from_nominal():
    values = [math.radians(v) for v in (-10, 0, 10)]
    schedule = Schedule.sweep('alpha', values, step_s=4.0)
    lead_in, *steps = schedule.segments
    assert not lead_in.flow_on and lead_in.state == NOMINAL.replace(alpha=values[0])
    assert [step.state.alpha for step in steps] == values
    assert all(step.flow_on and step.state.replace(alpha=0.0) == NOMINAL for step in steps)
    assert schedule.duration_s == 17.0
    with pytest.raises(TypeError):
        Schedule.sweep('yaw', [0.1], 1.0)


def test_sample_counts_do_not_accumulate_rounding():
    schedule = Schedule([Segment(0.33, NOMINAL)] * 10)
    counts = schedule.sample_counts(50.0)
    assert sum(counts) == round(3.3 * 50)
    assert set(counts) <= {16, 17}


def test_from_yaml_reads_the_documented_format(tmp_path):
    path = tmp_path / 'session.yaml'
    path.write_text('lead_in_s: 2.0\n'
                    'base: {A: 0.2}\n'
                    'steps:\n'
                    '  - {duration_s: 10, d: 0.015}\n'
                    '  - {duration_s: 5, alpha: 0.1745, flow_on: false}\n')
    schedule = Schedule.from_yaml(path)
    lead_in, first, second = schedule.segments
    assert lead_in == Segment(2.0, NOMINAL.replace(A=0.2, d=0.015), flow_on=False)
    assert first == Segment(10.0, NOMINAL.replace(A=0.2, d=0.015))
    assert second == Segment(5.0, NOMINAL.replace(A=0.2, alpha=0.1745), flow_on=False)


@pytest.mark.parametrize('text, message', [
    ('steps: []\n', 'non-empty'),
    ('steps:\n  - {duration_s: 1, yaw: 0.1}\n', 'yaw'),
    ('steps:\n  - {d: 0.01}\n', 'duration_s'),
    ('lead_in: 3\nsteps:\n  - {duration_s: 1}\n', 'lead_in'),
    ('base: {roll: 1}\nsteps:\n  - {duration_s: 1}\n', 'roll'),
    ('steps:\n  - {duration_s: -1}\n', 'duration_s'),
    ('steps: [3]\n', 'step 1 must be a mapping'),
    ('base: [1]\nsteps:\n  - {duration_s: 1}\n', 'base must be a mapping'),
    ('- 1\n', 'the schedule must be a mapping'),
])
def test_from_yaml_errors_name_the_file_and_the_problem(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as error:
        Schedule.from_yaml(path)
    assert str(path) in str(error.value)
