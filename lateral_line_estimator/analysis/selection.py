"""
The reasonable number of sensors M_r and the sensors chosen, by an explicit rule.

Rule (stored with every selection): within one ranking, M_r is the smallest M whose
grouped-CV R^2 of the random forest is within ``tolerance`` (0.01) of the best R^2 over
M = 1..9 of that ranking. Between the two rankings, the one whose model at its M_r has
the higher grouped-CV R^2 is chosen; on an exact tie the smaller M_r, then C2 (the
study's choice), wins.
"""

from dataclasses import dataclass
import json
import math
from pathlib import Path

from lateral_line_estimator.analysis.sensitivity import CRITERIA
from lateral_line_estimator.estimation.features import FEATURE_SETS
from lateral_line_estimator.layout import SENSORS, STATES

DEFAULT_TOLERANCE = 0.01


def rule_text(tolerance=DEFAULT_TOLERANCE):
    """Return the selection rule in words, as stored in ``SensorSelection.rule``."""
    return (f'M_r = smallest M whose grouped-CV R^2 (RF) is within {tolerance:g} of the '
            'best M of the same ranking; criterion = the ranking with the higher '
            'grouped-CV R^2 at its M_r (ties: smaller M_r, then C2)')


@dataclass(frozen=True)
class SensorSelection:
    """
    The sensors one state's model uses.

    ``criterion`` is 'C1' or 'C2', ``m_r`` the number of sensors, ``sensors`` the first
    ``m_r`` sensors of that criterion's ranking (rank order), ``rule`` how they were
    chosen.
    """

    criterion: str
    m_r: int
    sensors: tuple
    rule: str

    def __post_init__(self):
        object.__setattr__(self, 'sensors', tuple(self.sensors))
        if self.criterion not in CRITERIA:
            raise ValueError(f'unknown criterion {self.criterion!r}; known: {list(CRITERIA)}')
        if self.m_r != len(self.sensors) or self.m_r < 1:
            raise ValueError(f'm_r is {self.m_r} but sensors are {list(self.sensors)}')
        unknown = [name for name in self.sensors if name not in SENSORS]
        if unknown:
            raise ValueError(f'unknown sensor(s) {unknown}; known: {list(SENSORS)}')

    def to_dict(self):
        """Plain dict for analysis.json."""
        return {'criterion': self.criterion, 'm_r': self.m_r,
                'sensors': list(self.sensors), 'rule': self.rule}

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict` (extra keys, such as metrics, are ignored)."""
        return cls(criterion=data['criterion'], m_r=int(data['m_r']),
                   sensors=tuple(data['sensors']), rule=data['rule'])


def _score(r2):
    """Return R^2 as a sortable number: NaN (undefined) ranks below everything."""
    return -math.inf if r2 is None or math.isnan(r2) else r2


def choose_m_r(r2_by_m, tolerance=DEFAULT_TOLERANCE):
    """Return the smallest M whose R^2 is within ``tolerance`` of the best (``{M: R^2}``)."""
    if not r2_by_m:
        raise ValueError('no R^2 values to choose M_r from')
    best = max(_score(r2) for r2 in r2_by_m.values())
    return min(m for m, r2 in r2_by_m.items() if _score(r2) >= best - tolerance)


def select_sensors(rankings, rf_cv_r2, tolerance=DEFAULT_TOLERANCE):
    """
    Return the :class:`SensorSelection` of one state.

    ``rankings`` maps criterion to sensor names in rank order; ``rf_cv_r2`` maps
    criterion to ``{M: grouped-CV R^2 of RF on the first M sensors}``.
    """
    candidates = []
    for criterion in CRITERIA:
        m_r = choose_m_r(rf_cv_r2[criterion], tolerance)
        candidates.append((-_score(rf_cv_r2[criterion][m_r]), m_r, criterion != 'C2',
                           criterion))
    _, m_r, _, criterion = min(candidates)
    return SensorSelection(criterion=criterion, m_r=m_r,
                           sensors=tuple(rankings[criterion][:m_r]),
                           rule=rule_text(tolerance))


def load_selection(analysis_json_path, feature_set='sample'):
    """
    Return ``{state: SensorSelection}`` of the study experiments in an analysis.json.

    ``feature_set`` picks which feature set's selection to read. Joint-protocol
    experiments (``joint:<state>``) are not returned: a study experiment's selection is
    what a state's model is trained on.
    """
    path = Path(analysis_json_path)
    report = json.loads(path.read_text())
    selections = {}
    for name, experiment in report.get('experiments', {}).items():
        if experiment.get('protocol') != 'study':
            continue
        try:
            entry = experiment['feature_sets'][feature_set]['selection']
        except KeyError:
            raise ValueError(f'{path}: experiment {name!r} has no selection for feature '
                             f'set {feature_set!r}') from None
        selections[experiment['state']] = SensorSelection.from_dict(entry)
    return selections


def _state_option(text, option):
    """Split ``STATE=VALUE`` (or ``STATE:SET=VALUE``) into (STATE or STATE:SET, VALUE)."""
    state, _, value = text.partition('=')
    if state.partition(':')[0] not in STATES or not value:
        raise ValueError(f'{option} takes STATE=VALUE with STATE in {STATES}, got {text!r}')
    return state, value


def sensor_selection(analysis_path, overrides, feature_sets):
    """
    Return ``{(state, feature set): (sensors, selection record)}``.

    ``feature_sets`` is ``{state: candidate feature sets}``: the analysis
    (``analysis_path``, or None) holds one selection per feature set. ``overrides`` are
    ``--sensors`` texts (STATE=S1,S2,..., STATE=all or all); they apply to every
    candidate of their state (``STATE:SET=...``: to that feature set's only) and win
    over the analysis.
    """
    given = {}
    for text in overrides:
        if text == 'all':
            states, sensors, only = list(feature_sets), SENSORS, None
        else:
            target, names = _state_option(text, '--sensors')
            state, _, only = target.partition(':')
            if only and only not in FEATURE_SETS:
                raise ValueError(f'--sensors {text!r}: unknown feature set {only!r}; known: '
                                 f'{list(FEATURE_SETS)}')
            states = [state]
            sensors = SENSORS if names == 'all' else tuple(name.strip()
                                                           for name in names.split(','))
        for state in states:
            given.update(((state, feature_set), (sensors, {'source': 'given',
                                                           'm_r': len(sensors)}))
                         for feature_set in feature_sets.get(state, ())
                         if only in (None, '', feature_set))
    chosen = {}
    # The analysis is read only for the feature sets some state still needs sensors for.
    needed = sorted({feature_set for state, sets in feature_sets.items()
                     for feature_set in sets if (state, feature_set) not in given})
    if analysis_path is not None:
        for feature_set in needed:
            for state, selection in load_selection(analysis_path, feature_set).items():
                if feature_set in feature_sets.get(state, ()):
                    chosen[state, feature_set] = (tuple(selection.sensors), {
                        'source': analysis_path.name, 'criterion': selection.criterion,
                        'm_r': selection.m_r, 'rule': selection.rule})
    chosen.update(given)
    missing = sorted({state for state, sets in feature_sets.items() for feature_set in sets
                      if (state, feature_set) not in chosen})
    if missing:
        raise ValueError(f'no sensors for {missing}: pass --analysis analysis.json (analysed '
                         'with the feature sets asked for) or --sensors STATE=P0,PL1,...')
    return chosen
