"""
Convert the driver's :class:`~lateral_line_estimator.readings.Readings` to ROS messages.

Only valid readings become messages: a withheld pressure publishes nothing for that
frame, ``pressure/array`` goes out only when all nine are valid, and ``imu/data_raw``
only when the IMU is; so no NaN or inf ever reaches a topic.
"""

from lateral_line_estimator.layout import SENSOR_TOPICS, SENSORS
from sensor_msgs.msg import FluidPressure, Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Label of ``pressure/array``'s one layout dimension: the sensor names in data order.
PRESSURE_ARRAY_LABEL = ','.join(SENSORS)


def sensor_frame_ids(prefix):
    """Return the nine pressure frame ids: ``prefix`` + topic leaf (e.g. ``ll/p0``)."""
    return tuple(prefix + leaf for leaf in SENSOR_TOPICS)


def fluid_pressure_messages(readings, stamp, frame_ids):
    """Return [(sensor index, FluidPressure)] for the valid sensors of one frame, Pa."""
    messages = []
    for index in range(len(SENSORS)):
        if readings.pressure_valid[index]:
            message = FluidPressure(fluid_pressure=float(readings.pressure_pa[index]),
                                    variance=float(readings.pressure_variance_pa2[index]))
            message.header.stamp = stamp
            message.header.frame_id = frame_ids[index]
            messages.append((index, message))
    return messages


def pressure_array_message(readings):
    """Return the Float64MultiArray of the nine pressures (Pa), or None if any is invalid."""
    if not readings.all_valid:
        return None
    message = Float64MultiArray(data=readings.pressure_pa.tolist())
    message.layout.dim = [MultiArrayDimension(label=PRESSURE_ARRAY_LABEL, size=len(SENSORS),
                                              stride=len(SENSORS))]
    return message


def imu_message(readings, stamp, frame_id):
    """Return the Imu message (m/s^2, rad/s, no orientation), or None if the IMU is invalid."""
    if not readings.imu_valid:
        return None
    message = Imu()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    # The board sends no orientation; -1 marks it unknown (sensor_msgs/Imu convention).
    message.orientation_covariance[0] = -1.0
    (message.linear_acceleration.x, message.linear_acceleration.y,
     message.linear_acceleration.z) = readings.accel_mps2.tolist()
    (message.angular_velocity.x, message.angular_velocity.y,
     message.angular_velocity.z) = readings.gyro_radps.tolist()
    return message
