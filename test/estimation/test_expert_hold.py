"""``ExpertHold``: a mixture's expert keeps answering for its hold time, by frame stamps."""

from lateral_line_estimator.estimation.mixture import ExpertHold

#: 20 ms between frames (50 Hz), in ns.
PERIOD_NS = 20_000_000
STUDY, JOINT = 0, 1


def answers(hold, preferred, start_ns=0, period_ns=PERIOD_NS):
    """Return the answering expert per frame for the gate's ``preferred`` indices."""
    return [hold.choose(choice, start_ns + k * period_ns) for k, choice in enumerate(preferred)]


def test_without_hold_times_every_frame_follows_the_gate():
    preferred = [STUDY, JOINT, STUDY, STUDY, JOINT]
    assert answers(ExpertHold(('study', 'joint'), {}), preferred) == preferred


def test_an_expert_with_a_hold_time_gives_way_only_after_it():
    hold = ExpertHold(('study', 'joint'), {'joint': 0.1})
    # Joint at once (study has no hold), then study preferred from frame 3 on: joint goes
    # on answering until 0.1 s (5 periods) of study have passed, at frame 8.
    got = answers(hold, [STUDY, JOINT, JOINT] + [STUDY] * 8)
    assert got == [STUDY, JOINT, JOINT] + [JOINT] * 5 + [STUDY] * 3


def test_the_hold_counts_from_the_gates_last_change_of_mind():
    hold = ExpertHold(('study', 'joint'), {'joint': 0.1})
    preferred = [JOINT] + [STUDY] * 4 + [JOINT] + [STUDY] * 6
    # The joint frame at 5 restarts the clock: study answers from frame 11, not 5.
    assert answers(hold, preferred) == [JOINT] * 11 + [STUDY]


def test_time_comes_from_the_stamps_not_from_counting_frames():
    hold = ExpertHold(('study', 'joint'), {'joint': 1.0})
    # Frames 0.5 s apart: the second study frame is the 1.0 s one.
    got = answers(hold, [JOINT, STUDY, STUDY, STUDY], period_ns=500_000_000)
    assert got == [JOINT, JOINT, JOINT, STUDY]


def test_clear_forgets_the_expert_answering():
    hold = ExpertHold(('study', 'joint'), {'joint': 10.0})
    assert answers(hold, [JOINT, STUDY]) == [JOINT, JOINT]
    hold.clear()
    # A restarted stream may carry stamps from another clock: no hold carries over.
    assert hold.choose(STUDY, -5) == STUDY
