"""The explicit M_r rule, the criterion choice and SensorSelection round trips."""

from lateral_line_estimator.analysis import choose_m_r, select_sensors, SensorSelection
import pytest

RANKINGS = {'C1': ('PL4', 'PR4', 'P0', 'PL1', 'PR1', 'PL2', 'PR2', 'PL3', 'PR3'),
            'C2': ('P0', 'PL1', 'PR1', 'PL2', 'PR2', 'PL3', 'PR3', 'PL4', 'PR4')}


def test_m_r_is_the_smallest_m_within_the_tolerance_of_the_best():
    r2 = {1: 0.5, 2: 0.90, 3: 0.945, 4: 0.95, 5: 0.948, 6: 0.93}
    assert choose_m_r(r2) == 3
    assert choose_m_r(r2, tolerance=0.001) == 4
    assert choose_m_r({1: float('nan'), 2: 0.2}) == 2


def test_the_better_ranking_at_its_m_r_is_chosen():
    r2 = {'C1': {m: 0.97 if m >= 2 else 0.5 for m in range(1, 10)},
          'C2': {m: 0.96 if m >= 1 else 0.0 for m in range(1, 10)}}
    selection = select_sensors(RANKINGS, r2)
    assert (selection.criterion, selection.m_r, selection.sensors) == ('C1', 2, ('PL4', 'PR4'))
    assert 'within 0.01' in selection.rule


def test_a_tie_prefers_fewer_sensors_then_c2():
    same = dict.fromkeys(range(1, 10), 0.95)
    selection = select_sensors(RANKINGS, {'C1': same, 'C2': dict(same)})
    assert (selection.criterion, selection.m_r, selection.sensors) == ('C2', 1, ('P0',))
    fewer = select_sensors(RANKINGS, {'C1': same,
                                      'C2': {m: 0.5 if m < 3 else 0.95 for m in same}})
    assert (fewer.criterion, fewer.m_r) == ('C1', 1)


def test_selection_round_trips_and_validates():
    selection = SensorSelection('C2', 2, ('P0', 'PL1'), 'rule')
    assert SensorSelection.from_dict(dict(selection.to_dict(), r2=0.9)) == selection
    with pytest.raises(ValueError, match='m_r'):
        SensorSelection('C2', 3, ('P0', 'PL1'), 'rule')
    with pytest.raises(ValueError, match='unknown sensor'):
        SensorSelection('C2', 1, ('P9',), 'rule')
    with pytest.raises(ValueError, match='criterion'):
        SensorSelection('C3', 1, ('P0',), 'rule')
