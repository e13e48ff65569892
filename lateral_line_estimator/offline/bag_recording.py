"""
Simulated flume sessions recorded as bags, through the path the robot's bytes take.

Each sample of :class:`~lateral_line_estimator.sim.FlumeSimulator` becomes the board's
:class:`~lateral_line_estimator.driver.protocol.Frame` (built by the virtual STM32's
:func:`~lateral_line_estimator.sim.board.board_frames`), is encoded to the binary
wire format, parsed back by the driver's parser, judged by the driver's
:func:`~lateral_line_estimator.driver.readings.readings_from_frame` (with stuck detection)
and stamped by the driver's :class:`StampSmoother` from a receive time one
frame transfer after the sample. The messages follow the driver's rules
(``nodes/driver_messages.py``: withheld pressures publish nothing, an invalid IMU
publishes nothing) and are written to the bag at their stamp, with the ground truth of
the sample: docs/bags.md describes topics, stamps and ground truth. The frames are
written as the per-sensor topics, the whole-frame ``lateral_line/frame`` or both
(``RecordSettings.input_topics``), as the driver publishes them.

The driver's message builders use the ROS message classes; this module builds the same
messages with the ``rosbags`` typestore so that recording needs no ROS installation
(test_record_command.py proves the bag holds the messages the driver builds).
"""

import contextlib
from dataclasses import dataclass, field
import math
from pathlib import Path
import signal
import threading

from lateral_line_estimator.driver.protocol import BinaryFrameParser, encode_binary
from lateral_line_estimator.driver.readings import (DEFAULT_PRESSURE_VARIANCE_PA2,
                                                    readings_from_frame, StuckSensorDetector)
from lateral_line_estimator.driver.timestamps import StampSmoother
from lateral_line_estimator.frame_record import (encode_point, FIELDS, FRAME_ID_LEAF, FRAME_TOPIC,
                                                 RECORD)
from lateral_line_estimator.layout import SENSOR_TOPICS, SENSORS, STATES
from lateral_line_estimator.offline.bagio import (BagWriter, FLOW_ON_TOPIC, GROUND_TRUTH_TOPIC,
                                                  IMU_TOPIC, INPUTS, POINT_CLOUD2,
                                                  PRESSURE_TOPICS, recorded_topics,
                                                  relative_states_message, TYPESTORE)
from lateral_line_estimator.sim import FlumeSimulator, SimConfig
from lateral_line_estimator.sim.board import board_frames
from lateral_line_estimator.sim.schedule import Schedule, Segment
import numpy as np

#: Stamp of a recording's first sample by default: 2026-01-01T00:00:00Z, in ns. A fixed
#: start makes a bag a pure function of its command line.
DEFAULT_START_TIME_NS = 1_767_225_600 * 1_000_000_000
#: The driver's default baud rate (bit/s) and frame ids (serial_driver parameters).
BAUD_RATE = 921600
FRAME_ID_PREFIX = 'lateral_line/'
IMU_FRAME_ID = 'lateral_line/imu'
#: Bytes of one frame on the wire, in UART bits (8N1: 10 bits a byte).
_BITS_PER_BYTE = 10


@dataclass(frozen=True)
class RecordSettings:
    """
    How a session is recorded.

    ``rate_hz`` the board's frame rate (Hz); ``seed`` the simulator seed; ``storage``
    'mcap' or 'sqlite3'; ``namespace`` the robot namespace of every topic;
    ``start_time_ns`` the receive time (ns) of the first frame; ``sim_config`` the
    simulator's constants; ``input_topics`` the frames' topics written, of
    ``bagio.INPUTS`` ('sensors': the nine pressure topics and the IMU's; 'frame': the
    driver's ``lateral_line/frame``).
    """

    rate_hz: float = 50.0
    seed: int = 0
    storage: str = 'mcap'
    namespace: str = ''
    start_time_ns: int = DEFAULT_START_TIME_NS
    sim_config: SimConfig = field(default_factory=SimConfig)
    input_topics: tuple = ('sensors',)

    def __post_init__(self):
        unknown = [name for name in self.input_topics if name not in INPUTS]
        if unknown or not self.input_topics:
            raise ValueError(f'input_topics must name some of {list(INPUTS)}, got '
                             f'{list(self.input_topics)}')


def truncated(schedule, duration_s):
    """
    Return ``schedule`` cut (or its last segment held) to a total of ``duration_s`` s.

    ``duration_s`` None returns the schedule unchanged.
    """
    if duration_s is None:
        return schedule
    if not duration_s > 0:
        raise ValueError(f'duration must be positive, got {duration_s} s')
    segments, elapsed = [], 0.0
    for segment in schedule.segments:
        take = min(segment.duration_s, duration_s - elapsed)
        if take <= 0:
            break
        segments.append(Segment(take, segment.state, segment.flow_on))
        elapsed += take
    if elapsed < duration_s:
        last = segments.pop()
        segments.append(Segment(last.duration_s + duration_s - elapsed, last.state,
                                last.flow_on))
    return Schedule(tuple(segments))


def _time(stamp_ns):
    seconds, nanoseconds = divmod(int(stamp_ns), 1_000_000_000)
    return TYPESTORE.types['builtin_interfaces/msg/Time'](sec=seconds, nanosec=nanoseconds)


def _header(stamp_ns, frame_id):
    return TYPESTORE.types['std_msgs/msg/Header'](stamp=_time(stamp_ns), frame_id=frame_id)


def sensor_messages(readings, stamp_ns, frame_id_prefix=FRAME_ID_PREFIX,
                    imu_frame_id=IMU_FRAME_ID):
    """
    Return [(topic, rosbags message)] the driver publishes for one frame's Readings.

    The driver's rules: a withheld pressure publishes nothing; the IMU is published
    only when valid, with orientation covariance[0] = -1 (no orientation sent).
    """
    types = TYPESTORE.types
    messages = []
    for index, (sensor, leaf) in enumerate(zip(SENSORS, SENSOR_TOPICS)):
        if readings.pressure_valid[index]:
            messages.append((PRESSURE_TOPICS[sensor], types['sensor_msgs/msg/FluidPressure'](
                header=_header(stamp_ns, frame_id_prefix + leaf),
                fluid_pressure=readings.pressure_pa[index],
                variance=readings.pressure_variance_pa2[index])))
    if readings.imu_valid:
        vector = types['geometry_msgs/msg/Vector3']
        orientation_covariance = np.zeros(9)
        orientation_covariance[0] = -1.0
        messages.append((IMU_TOPIC, types['sensor_msgs/msg/Imu'](
            header=_header(stamp_ns, imu_frame_id),
            orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=orientation_covariance,
            angular_velocity=vector(*readings.gyro_radps),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=vector(*readings.accel_mps2),
            linear_acceleration_covariance=np.zeros(9))))
    return messages


def frame_message(readings, stamp_ns, frame_id_prefix=FRAME_ID_PREFIX):
    """Return (topic, rosbags message) of the driver's ``lateral_line/frame`` for Readings."""
    types = TYPESTORE.types
    point = encode_point(readings.pressure_pa, readings.pressure_valid, readings.accel_mps2,
                         readings.gyro_radps, readings.imu_valid)
    return FRAME_TOPIC, types[POINT_CLOUD2](
        header=_header(stamp_ns, frame_id_prefix + FRAME_ID_LEAF), height=1, width=1,
        fields=[types['sensor_msgs/msg/PointField'](name=spec.name, offset=spec.offset,
                                                    datatype=spec.datatype, count=spec.count)
                for spec in FIELDS],
        is_bigendian=False, point_step=RECORD.size, row_step=RECORD.size,
        data=np.frombuffer(point, dtype=np.uint8), is_dense=True)


def ground_truth_messages(state, flow_on):
    """Return [(topic, rosbags message)] of one frame's truth: states (SI) and flow flag."""
    return [(GROUND_TRUTH_TOPIC, relative_states_message(state, np.zeros(len(STATES)))),
            (FLOW_ON_TOPIC, TYPESTORE.types['std_msgs/msg/Bool'](data=bool(flow_on)))]


#: Longest session ``record_bag`` accepts, s: the whole simulated recording is held in
#: memory before it is written (some hundred MB per hour at 50 Hz), and a flume session
#: lasts minutes. Split longer sessions into several bags.
MAX_DURATION_S = 3 * 3600.0


@contextlib.contextmanager
def _sigint_requests_stop():
    """
    Within the block, SIGINT appends to the yielded list instead of raising.

    A ``KeyboardInterrupt`` raised inside the bag writer's write cut a record in two
    and left a bag that no reader opens; the loop checks the list between frames
    instead. Only where Python's own handler is in place (the main thread, SIGINT not
    ignored or taken by the caller) is it replaced, and it is restored after.
    """
    requests = []
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield requests
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: requests.append(signum))
    try:
        yield requests
    finally:
        signal.signal(signal.SIGINT, previous)


def record_bag(path, schedule, settings=RecordSettings(), progress=None):
    """
    Simulate ``schedule`` and write it as a bag at ``path`` (a new directory).

    Return a summary dict: frames, duration_s, lead_in_s (still water at the start),
    messages per topic, withheld pressure readings, bag size in bytes, and
    ``interrupted``. ``progress(frames_written, frames_total)``, if given, is called
    once per second of data. A Ctrl-C (SIGINT) while writing stops the recording after
    the frame being written: the bag is closed as it is (valid, shorter) and
    ``interrupted`` is True. A schedule longer than :data:`MAX_DURATION_S` raises
    ``ValueError``.
    """
    if not schedule.duration_s <= MAX_DURATION_S:
        raise ValueError(f'the session lasts {schedule.duration_s:g} s, more than the '
                         f'{MAX_DURATION_S:g} s one bag may hold')
    path = Path(path)
    simulator = FlumeSimulator(settings.sim_config, rate_hz=settings.rate_hz,
                               seed=settings.seed)
    recording = simulator.run(schedule)
    if len(recording) == 0:
        raise ValueError('the schedule holds no sample at this rate')
    parser = BinaryFrameParser()
    stuck = StuckSensorDetector()
    smoother = StampSmoother()
    latency_ns = math.ceil(_BITS_PER_BYTE * 80 * 1e9 / BAUD_RATE)
    topics = recorded_topics(settings.input_topics)
    counts = dict.fromkeys(topics, 0)
    withheld = 0
    written = 0
    interrupted = False
    every = max(1, round(settings.rate_hz))
    # The handler outlives the writer, so that a Ctrl-C cannot cut its close either.
    with _sigint_requests_stop() as stop_requests, \
            BagWriter(path, settings.storage, settings.namespace) as bag:
        for topic, (msgtype, qos) in topics.items():
            bag.add_topic(topic, msgtype, qos)
        for row, sent in enumerate(board_frames(recording, settings.rate_hz)):
            if stop_requests:
                interrupted = True  # the writer still closes the bag: valid, only shorter
                break
            (frame,) = parser.feed(encode_binary(sent))
            readings = readings_from_frame(frame, DEFAULT_PRESSURE_VARIANCE_PA2, stuck)
            withheld += readings.pressure_valid.count(False)
            receive_ns = settings.start_time_ns + round(row * 1e9 / settings.rate_hz) \
                + latency_ns
            stamp_ns = smoother.stamp(receive_ns, frame.mcu_time_us)
            # The driver publishes the whole frame first.
            messages = [frame_message(readings, stamp_ns)] \
                if 'frame' in settings.input_topics else []
            if 'sensors' in settings.input_topics:
                messages += sensor_messages(readings, stamp_ns)
            messages += ground_truth_messages(recording.state[row], recording.flow_on[row])
            for topic, message in messages:
                bag.write(topic, stamp_ns, message)
                counts[topic] += 1
            written = row + 1
            if progress is not None and written % every == 0:
                progress(written, len(recording))
    flowing = np.flatnonzero(recording.flow_on)
    lead_in = flowing[0] if len(flowing) else len(recording)
    return {'path': str(path), 'frames': written, 'interrupted': interrupted,
            'duration_s': written / settings.rate_hz,
            'lead_in_s': float(lead_in / settings.rate_hz), 'messages': counts,
            'withheld_readings': withheld,
            'size_bytes': sum(item.stat().st_size for item in path.rglob('*') if item.is_file())}
