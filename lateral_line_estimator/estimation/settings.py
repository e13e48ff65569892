"""
The estimator's settings: one dataclass, one parameter table, one set of defaults.

The ``estimator`` node declares its ROS parameters from :data:`ESTIMATOR_PARAMETERS`
with the defaults of :class:`EstimatorSettings`; ``lateral-line evaluate --bag`` and
the demo read the same parameters from a params YAML (:func:`read_params_file`) into
the same dataclass, and a test checks that ``config/params.yaml`` repeats these
defaults. ``OnlineEstimator`` and ``FrameSynchronizer`` take their keyword defaults from
:data:`DEFAULTS`, so no default is written twice.
"""

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import NamedTuple, Optional

from lateral_line_estimator.estimation.pretreatment import SmoothingSettings
from lateral_line_estimator.yaml_files import load_yaml

#: Aggregations of the per-sample predictions over the last K samples.
AGGREGATIONS = ('none', 'median', 'mean')
#: What the node subscribes to: the driver's whole-frame message (one per frame), or the
#: nine per-sensor pressure topics and the IMU's (bags recorded before the frame topic).
INPUTS = ('frame', 'sensors')


class ParameterInfo(NamedTuple):
    """
    One estimator parameter: name, description, inclusive ``bounds`` and when it applies.

    ``bounds`` is ``(lowest, highest)`` (ints for an integer, floats for a float
    parameter) or None; ``runtime`` True means a change on a running node takes effect
    at once, False that the node reads it once at start (its ROS parameter is read-only).
    """

    name: str
    description: str
    bounds: Optional[tuple] = None
    runtime: bool = False


#: Every estimator node parameter, in declaration order; the defaults are
#: :data:`DEFAULTS`' fields of the same name. The node's descriptors (ranges, read-only)
#: and :class:`EstimatorSettings`' checks both come from here.
ESTIMATOR_PARAMETERS = (
    ParameterInfo('models_dir', 'model bundle directory; empty: the installed models/'),
    ParameterInfo('states', 'states to estimate (d, A, f, phi, alpha, beta, gamma); empty: '
                            'all in the bundle'),
    ParameterInfo('aggregation', f'aggregation of the last aggregation_samples predictions: '
                                 f'{list(AGGREGATIONS)}'),
    ParameterInfo('aggregation_samples', 'integer: predictions aggregated (K)', (1, 1000)),
    ParameterInfo('publish_rate_hz', 'float (Hz): estimate publish rate; 0: every estimate',
                  (0.0, 1000.0)),
    ParameterInfo('frame_id', 'frame of relative_pose: the follower body (REP-103)',
                  runtime=True),
    ParameterInfo('tare_samples', 'integer: still-water samples averaged by a tare; 0: the '
                                  "bundle's", (0, 100_000)),
    ParameterInfo('hydrostatic_compensation',
                  'correct pressures for posture changes from the IMU gravity direction'),
    ParameterInfo('smoothing_sigma_s', "float (s): Gaussian smoothing sigma; 0: the bundle's "
                                       '(any other value must equal it: the forests were '
                                       'trained on it)', (0.0, 10.0)),
    ParameterInfo('smoothing_width_sigmas', 'window length in sigmas, checked as sigma',
                  (0.5, 10.0)),
    ParameterInfo('range_margin', "fraction of each feature's training span tolerated "
                                  'outside it', (0.0, 10.0)),
    ParameterInfo('max_gap_s', 'float (s): a longer pause between frames, or a jump back of '
                               'the stamps, restarts the feature windows', (0.01, 60.0)),
    # The node polls every sync_timeout_s / 2: 10 ms keeps that at 200 Hz at most.
    ParameterInfo('sync_timeout_s', "float (s): wait for a frame's missing messages",
                  (0.01, 10.0)),
    ParameterInfo('sync_hold_frames', 'integer: frames a lost sensor is held before it counts '
                                      'as missing', (0, 1000)),
    ParameterInfo('diagnostics_period_s', 'float (s): diagnostics publish period',
                  (0.01, 3600.0), runtime=True),
    ParameterInfo('input_topics', f"{list(INPUTS)}: the driver's whole-frame "
                                  'lateral_line/frame, or the per-sensor pressure/<sensor> and '
                                  'imu/data_raw topics (bags recorded without the frame '
                                  'topic)'),
)

_BOUNDS = {item.name: item.bounds for item in ESTIMATOR_PARAMETERS if item.bounds}
_KIND_NAMES = {str: 'a string', tuple: 'a list of strings', int: 'an integer',
               float: 'a number', bool: 'true or false'}


def check_value(name, value, kind):
    """
    Raise a ``ValueError`` naming ``name`` unless ``value`` is a ``kind`` within its bounds.

    An integer passes as a float; a boolean passes only as a boolean (``"no"`` is not
    false, and ``True`` is not 1).
    """
    if kind is float:
        valid = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif kind is int:
        valid = isinstance(value, int) and not isinstance(value, bool)
    else:
        valid = isinstance(value, kind)
    if not valid:
        raise ValueError(f'{name} must be {_KIND_NAMES[kind]}, got {value!r}')
    bounds = _BOUNDS.get(name)
    # Written so that NaN fails too.
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        raise ValueError(f'{name} must be from {bounds[0]} to {bounds[1]}, got {value!r}')


@dataclass(frozen=True)
class EstimatorSettings:
    """
    Every parameter of the estimator node (SI units; the unit is in the name).

    ``tare_samples`` 0 and ``smoothing_sigma_s`` 0 mean the bundle's; empty
    ``states`` means every state of the bundle and empty ``models_dir`` the shipped
    bundle. :data:`ESTIMATOR_PARAMETERS` describes each field.
    """

    models_dir: str = ''
    states: tuple = ()
    aggregation: str = 'median'
    aggregation_samples: int = 25
    publish_rate_hz: float = 0.0
    frame_id: str = 'base_link'
    tare_samples: int = 0
    hydrostatic_compensation: bool = True
    smoothing_sigma_s: float = 0.0
    smoothing_width_sigmas: float = 3.0
    range_margin: float = 0.5
    max_gap_s: float = 0.5
    sync_timeout_s: float = 0.1
    sync_hold_frames: int = 5
    diagnostics_period_s: float = 1.0
    input_topics: str = 'frame'

    def __post_init__(self):
        # A ROS string-array parameter declared without a value reads as None.
        object.__setattr__(self, 'states', tuple(self.states or ()))
        for item in fields(self):
            check_value(item.name, getattr(self, item.name), item.type)
        if self.aggregation not in AGGREGATIONS:
            raise ValueError(f'aggregation must be one of {list(AGGREGATIONS)}, got '
                             f'{self.aggregation!r}')
        if self.input_topics not in INPUTS:
            raise ValueError(f'input_topics must be one of {list(INPUTS)}, got '
                             f'{self.input_topics!r}')

    @classmethod
    def from_parameters(cls, parameters):
        """
        Return the settings of ``{parameter name: value}``; absent names keep defaults.

        An unknown name is a ``ValueError`` naming it, so a typo in a params file is
        not silently ignored.
        """
        known = {item.name for item in fields(cls)}
        unknown = sorted(set(parameters) - known)
        if unknown:
            raise ValueError(f'unknown estimator parameter(s) {unknown}; known: '
                             f'{sorted(known)}')
        return cls(**parameters)

    def with_states(self, states):
        """Return a copy estimating ``states`` (empty: all of the bundle's)."""
        return replace(self, states=tuple(states or ()))

    def estimator_options(self):
        """Return the :class:`OnlineEstimator` keyword arguments these settings give."""
        options = {'aggregation': self.aggregation,
                   'aggregation_samples': self.aggregation_samples,
                   'hydrostatic_compensation': self.hydrostatic_compensation,
                   'range_margin': self.range_margin, 'max_gap_s': self.max_gap_s}
        if self.states:
            options['states'] = self.states
        if self.tare_samples:
            options['tare_samples'] = int(self.tare_samples)
        if self.smoothing_sigma_s > 0:
            options['smoothing'] = SmoothingSettings(self.smoothing_sigma_s,
                                                     self.smoothing_width_sigmas)
        return options

    def sync_options(self):
        """Return the :class:`FrameSynchronizer` keyword arguments these settings give."""
        return {'timeout_s': self.sync_timeout_s, 'hold_frames': self.sync_hold_frames,
                'max_gap_s': self.max_gap_s}


#: The settings every default comes from.
DEFAULTS = EstimatorSettings()

#: The section of a params YAML that holds the estimator's parameters.
PARAMS_SECTION = '/**/estimator'


def read_params_file(path):
    """
    Return the :class:`EstimatorSettings` of a params YAML's ``/**/estimator`` section.

    That is the file the launch file passes to the node (``paths.default_params_file``);
    a missing section gives the defaults.
    """
    with open(Path(path), encoding='utf-8') as stream:
        data = load_yaml(stream, path) or {}
    section = data.get(PARAMS_SECTION, data.get('estimator', {})) if isinstance(data, dict) \
        else None
    parameters = section.get('ros__parameters', {}) if isinstance(section, dict) else None
    if not isinstance(parameters, dict):
        raise ValueError(f'{path}: the {PARAMS_SECTION} section must be a mapping with a '
                         'ros__parameters mapping')
    return EstimatorSettings.from_parameters(parameters)
