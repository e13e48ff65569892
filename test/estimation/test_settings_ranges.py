"""The estimator's parameter table: bounds and types checked by the settings themselves."""

from lateral_line_estimator.driver.serial_link import LinkSettings
from lateral_line_estimator.estimation.settings import (DEFAULTS, ESTIMATOR_PARAMETERS,
                                                        EstimatorSettings, read_params_file)
import pytest


def test_every_bounded_default_lies_within_its_bounds_and_the_table_covers_every_field():
    assert [item.name for item in ESTIMATOR_PARAMETERS] == list(DEFAULTS.__dataclass_fields__)
    for item in ESTIMATOR_PARAMETERS:
        if item.bounds is not None:
            low, high = item.bounds
            assert low <= getattr(DEFAULTS, item.name) <= high, item.name
    assert {item.name for item in ESTIMATOR_PARAMETERS if item.runtime} == {
        'frame_id', 'diagnostics_period_s'}


@pytest.mark.parametrize('name, value, message', [
    ('max_gap_s', -1.0, 'max_gap_s must be from 0.01 to 60.0'),
    ('diagnostics_period_s', 0.0, 'diagnostics_period_s must be from'),
    ('aggregation_samples', -7, 'aggregation_samples must be from 1 to 1000'),
    ('publish_rate_hz', float('nan'), 'publish_rate_hz must be from'),
    ('hydrostatic_compensation', 'no', 'hydrostatic_compensation must be true or false'),
    ('aggregation_samples', 2.5, 'aggregation_samples must be an integer'),
    ('aggregation', 'mode', 'aggregation must be one of'),
])
def test_a_bad_value_is_refused_naming_the_parameter(name, value, message):
    with pytest.raises(ValueError, match=message):
        EstimatorSettings(**{name: value})


def test_a_params_file_with_a_bad_value_is_refused(tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text('/**/estimator:\n  ros__parameters:\n    max_gap_s: -1.0\n')
    with pytest.raises(ValueError, match='max_gap_s must be from'):
        read_params_file(path)
    path.write_text('/**/estimator:\n  ros__parameters:\n    publish_rate_hz: 5\n')
    assert read_params_file(path).publish_rate_hz == 5  # an integer is a number


@pytest.mark.parametrize('name, value, message', [
    ('baud_rate', 4_000_000_000, 'baud_rate must be from 50 to 12000000'),
    ('baud_rate', 'fast', 'baud_rate must be an integer'),
    ('stuck_frames', 1, 'stuck_frames must be from 2'),
    ('reconnect_period_s', 0.0, 'reconnect_period_s must be from 0.01'),
    ('max_clock_drift_ppm', float('nan'), 'max_clock_drift_ppm must be from'),
])
def test_link_settings_refuse_values_out_of_range(name, value, message):
    with pytest.raises(ValueError, match=message):
        LinkSettings(port='/dev/null', **{name: value})


@pytest.mark.parametrize('text, problem', [
    ('/**/estimator: {ros__parameters: {aggregation: [}\n', 'not valid YAML'),
    ('- 1\n', 'must be a mapping'),
    ('/**/estimator: {ros__parameters: [1]}\n', 'must be a mapping'),
])
def test_a_malformed_params_file_is_one_line_naming_it(tmp_path, text, problem):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=problem) as error:
        read_params_file(path)
    assert str(path) in str(error.value) and '\n' not in str(error.value)
