"""
Convert the driver's :class:`~lateral_line_estimator.driver.readings.Readings` to ROS messages.

Only valid readings become messages: a withheld pressure publishes nothing for that
frame, ``pressure/array`` goes out only when all nine are valid, and ``imu/data_raw``
only when the IMU is; so no NaN or inf ever reaches a topic. The whole-frame
``lateral_line/frame`` carries every frame, its withheld readings marked invalid (and
written as 0): see ``nodes.frame_message``.
"""

from lateral_line_estimator.frame_record import FRAME_ID_LEAF
from lateral_line_estimator.layout import SENSOR_TOPICS, SENSORS
from lateral_line_estimator.nodes.frame_message import FrameMessage
from sensor_msgs.msg import FluidPressure, Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Label of ``pressure/array``'s one layout dimension: the sensor names in data order.
PRESSURE_ARRAY_LABEL = ','.join(SENSORS)


class DriverMessages:
    """
    Fill the driver's messages for one frame at a time.

    The messages are built once and refilled for every frame (building a message costs
    several times more than filling one, at 200 Hz that matters), so publish or copy
    them before the next call. Pressure frame ids are ``frame_id_prefix`` + the topic
    leaf (``lateral_line/p0`` ...), the whole frame's ``frame_id_prefix`` + ``array``.
    """

    def __init__(self, frame_id_prefix='lateral_line/', imu_frame_id='lateral_line/imu'):
        self._pressures = []
        for leaf in SENSOR_TOPICS:
            message = FluidPressure()
            message.header.frame_id = frame_id_prefix + leaf
            self._pressures.append(message)
        self._array = Float64MultiArray()
        self._array.layout.dim = [MultiArrayDimension(
            label=PRESSURE_ARRAY_LABEL, size=len(SENSORS), stride=len(SENSORS))]
        self._imu = Imu()
        self._imu.header.frame_id = imu_frame_id
        # The board sends no orientation; -1 marks it unknown (sensor_msgs/Imu convention).
        self._imu.orientation_covariance[0] = -1.0
        self._frame = FrameMessage(frame_id_prefix + FRAME_ID_LEAF)

    def frame(self, readings, stamp_ns):
        """Return the serialized whole-frame PointCloud2 (``nodes.frame_message``) of a frame."""
        return self._frame.serialized(stamp_ns, readings.pressure_pa, readings.pressure_valid,
                                      readings.accel_mps2, readings.gyro_radps,
                                      readings.imu_valid)

    def pressure(self, readings, stamp, index):
        """Return sensor ``index``'s FluidPressure (Pa), or None if it is not valid."""
        if not readings.pressure_valid[index]:
            return None
        message = self._pressures[index]
        message.header.stamp = stamp
        message.fluid_pressure = readings.pressure_pa[index]
        message.variance = readings.pressure_variance_pa2[index]
        return message

    def pressure_array(self, readings):
        """Return the Float64MultiArray of the nine pressures (Pa), or None if any is invalid."""
        if not readings.all_valid:
            return None
        self._array.data = list(readings.pressure_pa)
        return self._array

    def imu(self, readings, stamp):
        """Return the Imu message (m/s^2, rad/s, no orientation), or None if it is invalid."""
        if not readings.imu_valid:
            return None
        message = self._imu
        message.header.stamp = stamp
        accel, gyro = message.linear_acceleration, message.angular_velocity
        accel.x, accel.y, accel.z = readings.accel_mps2
        gyro.x, gyro.y, gyro.z = readings.gyro_radps
        return message
