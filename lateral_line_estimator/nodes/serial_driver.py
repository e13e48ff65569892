"""
The ``serial_driver`` node: the STM32 board's frames as ROS topics.

A thin wrapper around :class:`~lateral_line_estimator.driver.serial_link.SerialLink`: it
declares the parameters, creates the publishers and publishes from the link's reader
thread (never blocking the executor), and a timer publishes diagnostics. Topics
(relative, so a namespace per robot works; system-default QoS, reliable, per REP-2003):
``lateral_line/frame`` (PointCloud2: the whole frame as one stamped record, every
frame, withheld readings marked invalid; ``nodes.frame_message``; the estimator's
input), ``pressure/p0`` .. ``pressure/pr4`` (FluidPressure, Pa; only the frame's valid
sensors), ``pressure/array`` (Float64MultiArray; only frames with all nine valid),
``imu/data_raw`` (Imu); and the absolute ``/diagnostics`` (DiagnosticArray, statuses
named by the node's full name). docs/driver.md describes it all.

The whole frame goes out first (the estimator's latency), then the per-sensor topics;
each topic only while it has a subscriber: a message nobody has matched reaches nobody, and
skipping it saves its conversion and write. Whether a topic has one comes from its
publication-matched events (``nodes.matched_publisher``), not from asking every frame.
"""

import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from lateral_line_estimator.driver.readings import DEFAULT_PRESSURE_VARIANCE_PA2
from lateral_line_estimator.driver.serial_link import (BAUD_RATE_BOUNDS, CLOCK_DRIFT_PPM_BOUNDS,
                                                       LinkSettings, PORT_OPEN,
                                                       RECONNECT_PERIOD_S_BOUNDS, SerialLink,
                                                       STUCK_FRAMES_BOUNDS)
from lateral_line_estimator.frame_record import FRAME_TOPIC
from lateral_line_estimator.layout import SENSOR_TOPICS, SENSORS
from lateral_line_estimator.nodes.diagnostics import diagnostic_array, DIAGNOSTICS_TOPIC
from lateral_line_estimator.nodes.driver_messages import DriverMessages
from lateral_line_estimator.nodes.estimate_messages import stamp_to_time
from lateral_line_estimator.nodes.matched_publisher import MatchedPublisher
from lateral_line_estimator.nodes.parameters import declare_parameters, NodeParameter
from lateral_line_estimator.nodes.run import run_node
from rclpy.node import Node
from rclpy.qos import qos_profile_system_default
from sensor_msgs.msg import FluidPressure, Imu, PointCloud2
from std_msgs.msg import Float64MultiArray

#: Every parameter; units are in the names. Bounds are LinkSettings' (the link checks
#: them too); only diagnostics_period_s applies at run time, the rest is read once.
PARAMETERS = (
    NodeParameter('port', '/dev/ttyACM0', 'serial device of the STM32 board (a symlink is '
                                          'fine)'),
    NodeParameter('baud_rate', 921600, 'serial speed in bit/s (ignored by USB CDC and '
                                       'pseudo-terminals)', BAUD_RATE_BOUNDS),
    NodeParameter('frame_format', 'binary', "frame format of the board: 'binary' or 'csv' "
                                            '(docs/protocol.md)'),
    NodeParameter('frame_id_prefix', 'lateral_line/',
                  'pressure frame ids are this prefix + p0, pl1, ..., pr4; the whole '
                  "frame's this prefix + array"),
    NodeParameter('imu_frame_id', 'lateral_line/imu', 'frame id of imu/data_raw'),
    NodeParameter('timestamp_mode', 'smoothed',
                  "'smoothed': receive time de-jittered with the MCU clock; 'receive': raw "
                  'receive time'),
    NodeParameter('max_clock_drift_ppm', 100.0,
                  'MCU clock drift (ppm) the smoothed stamps follow; above it stamps restart',
                  CLOCK_DRIFT_PPM_BOUNDS),
    NodeParameter('reconnect_period_s', 1.0, 'retry period (s) while the port is missing',
                  RECONNECT_PERIOD_S_BOUNDS),
    NodeParameter('pressure_variance_pa2', [DEFAULT_PRESSURE_VARIANCE_PA2] * len(SENSORS),
                  'per-sensor pressure variance (Pa^2) in P0, PL1..PL4, PR1..PR4 order; 1.44 '
                  'is the MS5803-01BA white noise at OSR 4096 (1.2 Pa RMS)'),
    NodeParameter('stuck_frames', 25,
                  'identical consecutive readings after which a sensor is stuck and withheld',
                  STUCK_FRAMES_BOUNDS),
    NodeParameter('diagnostics_period_s', 1.0, 'diagnostics publish period (s)',
                  (0.01, 3600.0), runtime=True),
)


class SerialDriverNode(Node):
    """Publish the board's frames; see the module docstring for topics and parameters."""

    def __init__(self, **kwargs):
        super().__init__('serial_driver', **kwargs)
        value = declare_parameters(self, PARAMETERS,
                                   {'diagnostics_period_s': self._set_diagnostics_period})
        settings = LinkSettings(
            port=value['port'], baud_rate=value['baud_rate'],
            frame_format=value['frame_format'], reconnect_period_s=value['reconnect_period_s'],
            timestamp_mode=value['timestamp_mode'],
            max_clock_drift_ppm=value['max_clock_drift_ppm'],
            pressure_variance_pa2=tuple(value['pressure_variance_pa2']),
            stuck_frames=value['stuck_frames'])
        self._messages = DriverMessages(value['frame_id_prefix'], value['imu_frame_id'])
        # REP-2003: a sensor driver publishes with the system default (reliable) profile;
        # each subscriber picks its own (the estimator: sensor data, best effort).
        self._frame_publisher = MatchedPublisher(self, PointCloud2, FRAME_TOPIC,
                                                 qos_profile_system_default)
        self._pressure_publishers = [
            MatchedPublisher(self, FluidPressure, f'pressure/{leaf}', qos_profile_system_default)
            for leaf in SENSOR_TOPICS]
        self._array_publisher = MatchedPublisher(self, Float64MultiArray, 'pressure/array',
                                                 qos_profile_system_default)
        self._imu_publisher = MatchedPublisher(self, Imu, 'imu/data_raw',
                                               qos_profile_system_default)
        # The topics whose messages carry a builtin_interfaces/Time stamp.
        self._stamped_publishers = (*self._pressure_publishers, self._imu_publisher)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                            10)
        self._previous = None
        # The clock's own handle: its time (the ROS clock, sim time included) without
        # the rclpy Time object now() builds, which cost 70 us a frame at 50 Hz here.
        clock = self.get_clock().handle
        self.link = SerialLink(settings, self._publish,
                               clock_ns=lambda: clock.get_now().nanoseconds, log=self._log)
        self._diagnostics_timer = self.create_timer(value['diagnostics_period_s'],
                                                    self._publish_diagnostics)
        self.link.start()

    def _set_diagnostics_period(self, period_s):
        self._diagnostics_timer.timer_period_ns = int(round(period_s * 1e9))

    def _log(self, level, text):
        # One call site per severity: rclpy refuses a severity change at one call site.
        logger = self.get_logger()
        if level == 'info':
            logger.info(text)
        elif level == 'warn':
            logger.warning(text)
        else:
            logger.error(text)

    def _publish(self, readings, stamp_ns):
        """Publish one frame: called from the link's reader thread."""
        if not self.context.ok():
            return
        # A message is filled only for a topic with a subscriber: on the robot the
        # estimator reads the frame topic alone, and filling the ten others every frame
        # cost 80 us of cold CPU per frame on the test host.
        if self._frame_publisher.subscriptions:
            self._frame_publisher.publish(self._messages.frame(readings, stamp_ns))
        if self._array_publisher.subscriptions:
            _publish_unless_none(self._array_publisher, self._messages.pressure_array(readings))
        if not any(publisher.subscriptions for publisher in self._stamped_publishers):
            return
        stamp = stamp_to_time(stamp_ns, Time())
        for index, publisher in enumerate(self._pressure_publishers):
            if publisher.subscriptions:
                _publish_unless_none(publisher, self._messages.pressure(readings, stamp, index))
        if self._imu_publisher.subscriptions:
            _publish_unless_none(self._imu_publisher, self._messages.imu(readings, stamp))

    def _publish_diagnostics(self):
        status = self.link.status()
        now = time.monotonic()
        statuses = driver_statuses(self.get_fully_qualified_name(), status, self._previous, now)
        self._previous = (now, status)
        self._diagnostics_publisher.publish(
            diagnostic_array(self.get_clock().now().to_msg(), statuses))

    def destroy_node(self):
        """Stop the reader thread, which publishes and logs, before the publishers go away."""
        if not self.link.stop():
            self.get_logger().warning('serial reader did not end in time; its frames and '
                                      'messages are dropped from now on')
        super().destroy_node()


def _publish_unless_none(publisher, message):
    """Publish ``message``; None (a reading not valid this frame) publishes nothing."""
    if message is not None:
        publisher.publish(message)


WITHHELD_REASONS = ('board_flagged', 'out_of_range', 'stuck')


def _withheld_total(status):
    return sum(sum(status[f'withheld_{reason}'].values()) for reason in WITHHELD_REASONS)


def driver_statuses(node_name, status, previous, now):
    """
    Return the diagnostic status dicts of a link status snapshot taken at ``now``.

    ``previous`` is ``(monotonic time s, snapshot)`` of the last report or None; the
    frame rate (Hz) and the error increments are measured since then.
    """
    if previous is None:
        rate_hz, new_errors, new_withheld = 0.0, 0, 0
    else:
        then, before = previous
        rate_hz = (status['frames'] - before['frames']) / max(now - then, 1e-9)
        new_errors = sum(status[key] - before[key] for key in
                         ('crc_errors', 'length_errors', 'version_errors', 'field_errors',
                          'range_errors', 'dropped_frames', 'reader_errors'))
        new_withheld = _withheld_total(status) - _withheld_total(before)
    if status['port_state'] != PORT_OPEN:
        level, message = 'ERROR', f"port {status['port_state']}: {status['port_error']}"
    elif previous is not None and rate_hz == 0:
        level, message = 'ERROR', 'port open, no frames'
    elif new_errors:
        level, message = 'WARN', f'{new_errors} corrupted or dropped frames since last report'
    else:
        level, message = 'OK', 'receiving'
    link_values = {'port': status['port'], 'port_state': status['port_state'],
                   'frame_rate_hz': rate_hz}
    link_values.update((key, status[key]) for key in (
        'frames', 'crc_errors', 'length_errors', 'version_errors', 'field_errors',
        'range_errors', 'resyncs', 'discarded_bytes', 'sequence_gaps', 'dropped_frames',
        'sequence_resets', 'reconnects', 'port_errors', 'stamp_restarts', 'callback_errors',
        'reader_errors'))
    age = status['last_frame_age_s']
    link_values['last_frame_age_s'] = 'never' if age is None else age

    sensor_values = {key: status[key] for key in (
        'imu_invalid_frames', 'imu_withheld_board_flagged', 'imu_withheld_out_of_range')}
    sensor_values['stuck_now'] = ' '.join(status['stuck_now']) or 'none'
    for reason in WITHHELD_REASONS:
        sensor_values[f'withheld_{reason}'] = ' '.join(
            f'{name}:{count}' for name, count in status[f'withheld_{reason}'].items()
            if count) or 'none'
    if status['stuck_now']:
        sensor_level, sensor_message = 'WARN', f"stuck: {' '.join(status['stuck_now'])}"
    elif new_withheld:
        sensor_level = 'WARN'
        sensor_message = f'{new_withheld} readings withheld since last report'
    else:
        sensor_level, sensor_message = 'OK', 'all readings valid'
    hardware_id = f"{node_name}: {status['port']}"
    return [
        {'name': f'{node_name}: serial link', 'level': level, 'message': message,
         'hardware_id': hardware_id, 'values': link_values},
        {'name': f'{node_name}: pressure sensors', 'level': sensor_level,
         'message': sensor_message, 'hardware_id': hardware_id, 'values': sensor_values},
    ]


def main(args=None):
    """Run the serial driver until SIGINT or SIGTERM; a bad parameter exits with code 1."""
    return run_node('serial_driver', SerialDriverNode, args)


if __name__ == '__main__':
    sys.exit(main())
