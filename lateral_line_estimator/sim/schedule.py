"""
Flume sessions as a list of held states: what the simulator and the virtual board run.

A session starts in still water (flume and fin stopped) at the first step's posture, as
a real one does: that is when the robot takes its tare. Then each step holds a relative
state (SI units) with the flow on for its duration.

YAML format (every key but ``steps`` optional; state values in SI: m, rad, Hz)::

    lead_in_s: 5.0          # still water at the first step's posture, s
    base: {A: 0.349}        # states every step starts from (default: layout nominals)
    steps:
      - {duration_s: 20.0, d: 0.015}
      - {duration_s: 10.0, alpha: 0.1745, flow_on: true}
"""

from dataclasses import dataclass
import math

from lateral_line_estimator.layout import NOMINAL, RelativeState, STATES
from lateral_line_estimator.yaml_files import load_yaml

_STEP_KEYS = {'duration_s', 'flow_on', *STATES}
_SCHEDULE_KEYS = {'lead_in_s', 'base', 'steps'}


def _check_keys(mapping, known, source, where):
    """Raise ``ValueError`` naming ``source`` unless ``mapping`` is a dict of known keys."""
    if not isinstance(mapping, dict):
        raise ValueError(f'{source}: {where} must be a mapping')
    unknown = sorted(set(mapping) - set(known))
    if unknown:
        raise ValueError(f'{source}: {where} has unknown key(s) {unknown}; '
                         f'known: {sorted(known)}')


@dataclass(frozen=True)
class Segment:
    """``duration_s`` (s) holding ``state`` (``RelativeState``), flow on or still water."""

    duration_s: float
    state: RelativeState
    flow_on: bool = True

    def __post_init__(self):
        if not (self.duration_s >= 0 and math.isfinite(self.duration_s)):
            raise ValueError(f'segment duration_s must be a finite number of s >= 0, got '
                             f'{self.duration_s}')


@dataclass(frozen=True)
class Schedule:
    """A flume session: segments run one after the other."""

    segments: tuple

    def __post_init__(self):
        object.__setattr__(self, 'segments', tuple(self.segments))
        if not self.segments:
            raise ValueError('a schedule needs at least one segment')
        if not self.duration_s > 0:
            raise ValueError('a schedule needs a duration above 0 s: it holds no sample')

    @property
    def duration_s(self):
        """Return the total duration, s."""
        return sum(segment.duration_s for segment in self.segments)

    def sample_counts(self, rate_hz):
        """
        Return the number of samples of each segment at ``rate_hz`` (Hz).

        Segment ends are rounded to samples on the session's clock, so rounding never
        accumulates: the counts add up to ``round(duration_s * rate_hz)``.
        """
        ends, counts, start = 0.0, [], 0
        for segment in self.segments:
            ends += segment.duration_s
            stop = int(round(ends * rate_hz))
            counts.append(stop - start)
            start = stop
        return counts

    @classmethod
    def _with_lead_in(cls, steps, lead_in_s):
        lead_in = [Segment(lead_in_s, steps[0].state, flow_on=False)] if lead_in_s > 0 else []
        return cls(tuple(lead_in + list(steps)))

    @classmethod
    def steady(cls, state, duration_s, lead_in_s=5.0):
        """Return still water for ``lead_in_s`` s, then ``state`` with the flow on."""
        return cls._with_lead_in([Segment(duration_s, state)], lead_in_s)

    @classmethod
    def sweep(cls, name, values, step_s, lead_in_s=5.0, base=NOMINAL):
        """Return a lead-in, then state ``name`` stepped through ``values`` (SI), step_s each."""
        values = list(values)
        if not values:
            raise ValueError('a sweep needs at least one value')
        steps = [Segment(step_s, base.replace(**{name: float(value)})) for value in values]
        return cls._with_lead_in(steps, lead_in_s)

    @classmethod
    def from_dict(cls, data, source='schedule'):
        """Build from the YAML format's mapping; errors name ``source`` and the bad key."""
        _check_keys(data, _SCHEDULE_KEYS, source, 'the schedule')
        base_values = data.get('base') or {}
        _check_keys(base_values, STATES, source, 'base')
        base = NOMINAL.replace(**{key: float(value) for key, value in base_values.items()})
        steps = data.get('steps')
        if not isinstance(steps, list) or not steps:
            raise ValueError(f'{source}: steps must be a non-empty list')
        segments = []
        for number, step in enumerate(steps, start=1):
            _check_keys(step, _STEP_KEYS, source, f'step {number}')
            if 'duration_s' not in step:
                raise ValueError(f'{source}: step {number} needs duration_s')
            state = base.replace(**{key: float(step[key]) for key in STATES if key in step})
            flow_on = step.get('flow_on', True)
            if not isinstance(flow_on, bool):
                raise ValueError(f'{source}: step {number} flow_on must be true or false, '
                                 f'got {flow_on!r}')
            segments.append(Segment(float(step['duration_s']), state, flow_on))
        lead_in_s = float(data.get('lead_in_s', 5.0))
        if not (lead_in_s >= 0 and math.isfinite(lead_in_s)):
            raise ValueError(f'{source}: lead_in_s must be a finite number of s >= 0, '
                             f'got {lead_in_s}')
        return cls._with_lead_in(segments, lead_in_s)

    @classmethod
    def from_yaml(cls, path):
        """
        Read a schedule from a YAML file (format in the module docstring).

        Any problem, malformed YAML included, raises one ``ValueError`` line naming the
        file (``OSError`` if it cannot be read).
        """
        with open(path, encoding='utf-8') as stream:
            data = load_yaml(stream, path)
        try:
            return cls.from_dict(data, source=str(path))
        except (TypeError, ValueError) as error:
            message = str(error)
            raise ValueError(message if message.startswith(str(path)) else f'{path}: {message}') \
                from None
