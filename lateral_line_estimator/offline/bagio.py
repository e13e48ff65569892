"""
Read and write rosbag2 bags of the lateral line's topics with ``rosbags`` (no ROS needed).

Topics, relative to the robot's namespace (docs/bags.md): ``pressure/p0`` ..
``pressure/pr4`` (sensor_msgs/FluidPressure, Pa) and ``imu/data_raw`` (sensor_msgs/Imu),
and the driver's whole-frame ``lateral_line/frame`` (sensor_msgs/PointCloud2, one
``frame_record`` per frame), recorded with the sensor-data QoS (best effort, keep last 5);
``ground_truth/relative_states`` (std_msgs/Float64MultiArray, the layout of the
estimator's ``relative_states``: seven true states in ``layout.STATES`` order, SI, then
seven standard deviations, 0 for truth) and ``ground_truth/flow_on`` (std_msgs/Bool,
False during the still-water lead-in), both reliable. Float64MultiArray and Bool have no
header: a frame's ground truth is the last message logged at or before its stamp
(``offline.bag_evaluation.BagFrames.truth_at``); ``record`` logs one at every frame's stamp.

Bags are MCAP (zstd-compressed chunks) by default, SQLite3 on request. Reading accepts
any rosbag2 bag, e.g. one ``ros2 bag record`` made on the robot: the namespace of the
sensor topics is found from the topic names unless given, ground truth is optional, and
the frames come from the per-sensor topics or the whole-frame one (:attr:`BagReader.inputs`).
"""

from dataclasses import dataclass

from lateral_line_estimator.frame_record import decode_frame, FRAME_TOPIC, FrameError
from lateral_line_estimator.layout import RELATIVE_STATES_LABELS, SENSOR_TOPICS, SENSORS, STATES
import numpy as np
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import (CompressionFormat, CompressionMode, Reader,
                             StoragePlugin, Writer, WriterError)
from rosbags.typesys import get_typestore, Stores

#: Storage formats a bag may be written in; the first is the default.
STORAGES = ('mcap', 'sqlite3')
#: rosbag2 metadata version written: the one of ROS 2 Jazzy's ``ros2 bag``.
BAG_VERSION = 9

#: Topic (relative to the robot's namespace) of each sensor, in ``layout.SENSORS`` order.
PRESSURE_TOPICS = {sensor: f'pressure/{leaf}' for sensor, leaf in zip(SENSORS, SENSOR_TOPICS)}
IMU_TOPIC = 'imu/data_raw'
GROUND_TRUTH_TOPIC = 'ground_truth/relative_states'
FLOW_ON_TOPIC = 'ground_truth/flow_on'

FLUID_PRESSURE = 'sensor_msgs/msg/FluidPressure'
IMU = 'sensor_msgs/msg/Imu'
POINT_CLOUD2 = 'sensor_msgs/msg/PointCloud2'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
BOOL = 'std_msgs/msg/Bool'

#: Labels of the two layout dimensions of ``relative_states`` (and of its ground truth).
QUANTITY_LABEL, STATES_LABEL = RELATIVE_STATES_LABELS

_INFINITE = QosTime(0, 0)
#: rclpy's ``qos_profile_sensor_data``: what the bags record the sensor topics with (the
#: driver offers the system default, reliable; docs/bags.md says why the bags differ).
SENSOR_DATA_QOS = Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT,
                      QosDurability.VOLATILE, _INFINITE, _INFINITE, QosLiveliness.SYSTEM_DEFAULT,
                      _INFINITE, False)
#: Reliable, keep last 10: the ground-truth topics.
RELIABLE_QOS = SENSOR_DATA_QOS._replace(depth=10, reliability=QosReliability.RELIABLE)

#: Message types (and the QoS they are recorded with) of the topics ``record`` can write.
RECORDED_TOPICS = {
    **{topic: (FLUID_PRESSURE, SENSOR_DATA_QOS) for topic in PRESSURE_TOPICS.values()},
    IMU_TOPIC: (IMU, SENSOR_DATA_QOS),
    FRAME_TOPIC: (POINT_CLOUD2, SENSOR_DATA_QOS),
    GROUND_TRUTH_TOPIC: (FLOAT64_MULTI_ARRAY, RELIABLE_QOS),
    FLOW_ON_TOPIC: (BOOL, RELIABLE_QOS),
}
#: The frames' two inputs, as the estimator's ``input_topics`` names them.
INPUTS = ('frame', 'sensors')
#: The topics of each input.
INPUT_TOPICS = {'frame': (FRAME_TOPIC,), 'sensors': (*PRESSURE_TOPICS.values(), IMU_TOPIC)}


def recorded_topics(inputs):
    """Return the part of :data:`RECORDED_TOPICS` a bag of ``inputs`` holds (truth included)."""
    left_out = {topic for name in INPUTS if name not in inputs for topic in INPUT_TOPICS[name]}
    return {topic: spec for topic, spec in RECORDED_TOPICS.items() if topic not in left_out}


#: The ROS 2 Jazzy message definitions, which serialise and decode CDR without ROS.
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def normalise_namespace(namespace):
    """Return ``namespace`` as '' (the root) or '/name[/name...]' without a trailing slash."""
    parts = [part for part in str(namespace or '').split('/') if part]
    return ''.join(f'/{part}' for part in parts)


def absolute_topic(namespace, topic):
    """Return the absolute name of a topic relative to ``namespace``."""
    return f'{normalise_namespace(namespace)}/{topic}'


def sensor_namespaces(topic_names):
    """Return the set of namespaces under which ``topic_names`` hold lateral line sensor topics."""
    leaves = [*PRESSURE_TOPICS.values(), IMU_TOPIC, FRAME_TOPIC]
    return {normalise_namespace(name[:-len(leaf)]) for name in topic_names for leaf in leaves
            if name == f'/{leaf}' or name.endswith(f'/{leaf}')}


def detect_namespace(topic_names):
    """
    Return the namespace of the lateral line's sensor topics among ``topic_names``.

    Raises ``ValueError`` when no name ends in a sensor topic, or when the sensors are
    recorded under several namespaces (several robots: the caller must choose one).
    """
    found = sensor_namespaces(topic_names)
    if not found:
        raise ValueError(f'no lateral line topics ({", ".join(PRESSURE_TOPICS.values())}, '
                         f'{IMU_TOPIC}, {FRAME_TOPIC}) in {sorted(topic_names)}')
    if len(found) > 1:
        raise ValueError(f'sensor topics under several namespaces {sorted(found)}: '
                         'choose one with the namespace option')
    return found.pop()


def playback_qos(profiles, sensor_topic):
    """
    Return the QoS (rosbags Qos) to publish a recorded topic with, as ``ros2 bag play`` does.

    ``profiles`` are the publishers' offered QoS recorded in the bag: best effort if any
    publisher was, transient local only if all were, keep last the largest depth. Without
    any, ``sensor_topic`` chooses the sensor-data QoS, otherwise reliable (depth 10).
    """
    if not profiles:
        return SENSOR_DATA_QOS if sensor_topic else RELIABLE_QOS
    best_effort = any(qos.reliability == QosReliability.BEST_EFFORT for qos in profiles)
    transient = all(qos.durability == QosDurability.TRANSIENT_LOCAL for qos in profiles)
    depth = max([qos.depth for qos in profiles if qos.history == QosHistory.KEEP_LAST] + [0])
    return SENSOR_DATA_QOS._replace(
        depth=depth or RELIABLE_QOS.depth,
        reliability=QosReliability.BEST_EFFORT if best_effort else QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if transient else QosDurability.VOLATILE)


class BagWriter:
    """
    Write a rosbag2 bag, one topic at a time declared with its type and QoS.

    ``storage`` is one of :data:`STORAGES` (MCAP chunks are zstd-compressed);
    ``namespace`` prefixes every topic. Use as a context manager; the bag directory
    ``path`` must not exist yet.
    """

    def __init__(self, path, storage='mcap', namespace=''):
        if storage not in STORAGES:
            raise ValueError(f'unknown storage {storage!r}; known: {list(STORAGES)}')
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self.path = path
        self.namespace = normalise_namespace(namespace)
        try:
            self._writer = Writer(path, version=BAG_VERSION, storage_plugin=plugin)
        except WriterError as error:
            raise ValueError(f'{path}: {error}') from None
        if storage == 'mcap':
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._connections = {}

    def __enter__(self):
        """Open the bag for writing."""
        try:
            self._writer.open()
        except WriterError as error:
            raise ValueError(f'{self.path}: {error}') from None
        return self

    def __exit__(self, error_type, error, traceback):
        """Close the bag (writing its metadata), or abort it after an error."""
        if error_type is None:
            self._writer.close()
        else:
            self._writer.abort()
        return False

    def add_topic(self, topic, msgtype, qos):
        """Declare ``topic`` (relative) with its message type and offered QoS (rosbags Qos)."""
        self._connections[topic] = self._writer.add_connection(
            absolute_topic(self.namespace, topic), msgtype, typestore=TYPESTORE,
            offered_qos_profiles=[qos])

    def write(self, topic, log_time_ns, message):
        """Serialise a rosbags message and write it at ``log_time_ns`` (ns)."""
        connection = self._connections[topic]
        self._writer.write(connection, int(log_time_ns),
                           TYPESTORE.serialize_cdr(message, connection.msgtype))


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: absolute ``name``, ``msgtype``, recorded QoS (rosbags Qos list)."""

    name: str
    msgtype: str
    qos: tuple
    count: int


class BagReader:
    """
    An open rosbag2 bag (MCAP or SQLite3 directory, or a single .mcap/.db3 file).

    ``namespace`` is the robot namespace of the lateral line topics; None finds it from
    the topic names (see :func:`detect_namespace`). Use as a context manager.
    """

    def __init__(self, path, namespace=None):
        self.path = path
        self._requested_namespace = namespace
        try:
            self._reader = Reader(path)
        except OSError:
            raise  # a missing or unreadable path says so itself
        except Exception as error:  # noqa: B902 - a corrupted metadata file raises any kind
            raise ValueError(f'{path}: not a readable rosbag2 bag: {_reason(error)}') from None

    def __enter__(self):
        """Open the bag and resolve the namespace."""
        try:
            self._reader.open()
        except Exception as error:  # noqa: B902 - a corrupted summary raises any kind
            raise ValueError(f'{self.path}: not a readable rosbag2 bag: {_reason(error)}') \
                from None
        names = [connection.topic for connection in self._reader.connections]
        try:
            self.namespace = (detect_namespace(names) if self._requested_namespace is None
                              else normalise_namespace(self._requested_namespace))
        except ValueError as error:
            self._reader.close()
            raise ValueError(f'{self.path}: {error}') from None
        return self

    def __exit__(self, error_type, error, traceback):
        """Close the bag."""
        self._reader.close()
        return False

    @property
    def topics(self):
        """Return {absolute name: :class:`BagTopic`} of every topic in the bag."""
        topics = {}
        for connection in self._reader.connections:
            previous = topics.get(connection.topic)
            qos = tuple(getattr(connection.ext, 'offered_qos_profiles', ()) or ())
            count = connection.msgcount + (previous.count if previous else 0)
            topics[connection.topic] = BagTopic(
                connection.topic, connection.msgtype,
                (previous.qos if previous else ()) + qos, count)
        return topics

    @property
    def start_time_ns(self):
        """Return the log time (ns) of the bag's first message."""
        return self._reader.start_time

    def relative(self, name):
        """Return a topic name relative to the namespace, or None if it lies outside."""
        prefix = self.namespace + '/'
        return name[len(prefix):] if name.startswith(prefix) else None

    def raw_messages(self, topics=None):
        """
        Yield ``(absolute topic, msgtype, log time ns, CDR bytes)`` in log order.

        ``topics`` limits it to those absolute names (default: every topic).
        """
        connections = [connection for connection in self._reader.connections
                       if topics is None or connection.topic in topics]
        if not connections:
            return
        count = 0
        messages = self._reader.messages(connections=connections)
        while True:
            try:
                connection, log_time_ns, data = next(messages)
            except StopIteration:
                return
            except Exception as error:  # noqa: B902 - corrupted chunks raise any kind
                raise ValueError(f'{self.path}: corrupted bag data after {count} messages: '
                                 f'{_reason(error)}') from None
            count += 1
            yield connection.topic, connection.msgtype, log_time_ns, data

    @property
    def inputs(self):
        """
        Return the frame inputs the bag holds, of :data:`INPUTS`, in that order.

        'frame': the whole-frame topic as PointCloud2; 'sensors': a pressure topic as
        FluidPressure.
        """
        topics = self.topics
        held = {
            'frame': getattr(topics.get(absolute_topic(self.namespace, FRAME_TOPIC)),
                             'msgtype', None) == POINT_CLOUD2,
            'sensors': any(getattr(topics.get(absolute_topic(self.namespace, topic)),
                                   'msgtype', None) == FLUID_PRESSURE
                           for topic in PRESSURE_TOPICS.values())}
        return tuple(name for name in INPUTS if held[name])

    def lateral_line_messages(self, input_topics='sensors'):
        """
        Yield the decoded lateral line messages of one input in log order, as tuples.

        With ``input_topics`` 'sensors' ``('pressure', log_ns, sensor, stamp_ns,
        pressure_pa)`` and ``('imu', log_ns, stamp_ns, accel_mps2 (3,), gyro_radps
        (3,))``; with 'frame' ``('frame', log_ns, frame_record.DecodedFrame)``, or
        ``('bad_frame', log_ns, reason)`` for a message that is no frame record (the
        estimator node counts and skips those too). Always ``('truth', log_ns, values
        (7,), stds (7,))`` and ``('flow_on', log_ns, bool)``; topics of other types or
        names are skipped.
        """
        if input_topics not in INPUTS:
            raise ValueError(f'input_topics must be one of {list(INPUTS)}, got {input_topics!r}')
        sensors = {topic: sensor for sensor, topic in PRESSURE_TOPICS.items()}
        wanted = {absolute_topic(self.namespace, topic): topic
                  for topic in (*INPUT_TOPICS[input_topics], GROUND_TRUTH_TOPIC, FLOW_ON_TOPIC)}
        for name, msgtype, log_ns, data in self.raw_messages(set(wanted) & set(self.topics)):
            try:
                decoded = self._decoded(wanted[name], sensors, msgtype, log_ns, data)
            except Exception as error:  # noqa: B902 - the CDR decoder raises any kind
                raise ValueError(f'{self.path}: undecodable {msgtype} message on {name} at '
                                 f'{log_ns} ns: {_reason(error)}') from None
            if decoded is not None:
                yield decoded

    @staticmethod
    def _decoded(topic, sensors, msgtype, log_ns, data):
        """Return one lateral line message as the tuple of :meth:`lateral_line_messages`."""
        if topic in sensors and msgtype == FLUID_PRESSURE:
            message = TYPESTORE.deserialize_cdr(data, msgtype)
            return ('pressure', log_ns, sensors[topic], _stamp_ns(message.header),
                    float(message.fluid_pressure))
        if topic == FRAME_TOPIC and msgtype == POINT_CLOUD2:
            try:
                return 'frame', log_ns, decode_frame(TYPESTORE.deserialize_cdr(data, msgtype))
            except FrameError as error:
                return 'bad_frame', log_ns, str(error)
        if topic == IMU_TOPIC and msgtype == IMU:
            message = TYPESTORE.deserialize_cdr(data, msgtype)
            accel, gyro = message.linear_acceleration, message.angular_velocity
            return ('imu', log_ns, _stamp_ns(message.header),
                    np.array([accel.x, accel.y, accel.z]), np.array([gyro.x, gyro.y, gyro.z]))
        if topic == GROUND_TRUTH_TOPIC and msgtype == FLOAT64_MULTI_ARRAY:
            values, stds = decode_relative_states(TYPESTORE.deserialize_cdr(data, msgtype))
            return 'truth', log_ns, values, stds
        if topic == FLOW_ON_TOPIC and msgtype == BOOL:
            return 'flow_on', log_ns, bool(TYPESTORE.deserialize_cdr(data, msgtype).data)
        return None


def _reason(error):
    """Return an exception as one short line: its type and the first line of its text."""
    text = str(error).strip().splitlines()
    return f'{type(error).__name__}: {text[0][:200]}' if text else type(error).__name__


def _stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def relative_states_message(values, stds):
    """Return a rosbags Float64MultiArray in the ``relative_states`` layout (SI units)."""
    types = TYPESTORE.types
    dimension = types['std_msgs/msg/MultiArrayDimension']
    layout = types['std_msgs/msg/MultiArrayLayout'](
        dim=[dimension(label=QUANTITY_LABEL, size=2, stride=2 * len(STATES)),
             dimension(label=STATES_LABEL, size=len(STATES), stride=len(STATES))],
        data_offset=0)
    data = np.concatenate([np.asarray(values, float).reshape(len(STATES)),
                           np.asarray(stds, float).reshape(len(STATES))])
    return types[FLOAT64_MULTI_ARRAY](layout=layout, data=data)


def decode_relative_states(message):
    """Return (values (7,), stds (7,)) of a ``relative_states`` layout message, SI units."""
    labels = [dim.label for dim in message.layout.dim]
    data = np.asarray(message.data, dtype=float)
    if labels != [QUANTITY_LABEL, STATES_LABEL] or data.shape != (2 * len(STATES),):
        raise ValueError(f'not a relative_states layout: labels {labels}, {data.size} values')
    return data[:len(STATES)], data[len(STATES):]
