"""A raw pseudo-terminal pair and a known board frame, for the driver tests."""

import os
import tty

from lateral_line_estimator.driver.protocol import Frame


def open_pty():
    """Return ``(master fd, slave path)`` of a new raw pseudo-terminal (the slave closed)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    return master, path


def sample_frame(seq, status=0):
    """Return a valid frame whose pressures (Pa) encode the sensor index and ``seq``."""
    return Frame(seq, seq * 20000, tuple(100000 + 100 * k + seq for k in range(9)),
                 (21.5,) * 9, (0.1, -0.2, 9.807), (0.01, 0.02, -0.03), status)


def frames_with_faults():
    """
    Return 40 sample frames, three of them faulty in the ways the driver must withhold.

    Frame 10: the board flags PL3; frame 20: P0 above the MS5803-01BA's 130 kPa; frame
    30: the board flags its IMU.
    """
    frames = [sample_frame(seq) for seq in range(40)]
    frames[10] = sample_frame(10, status=1 << 3)
    frames[20] = frames[20]._replace(pressure_pa=(130001, *frames[20].pressure_pa[1:]))
    frames[30] = sample_frame(30, status=1 << 9)
    return frames


def published_counts_with_faults(leaves):
    """
    Return what the driver publishes of :func:`frames_with_faults`: messages per topic.

    ``leaves`` names the pressure topics; the keys are theirs, ``'imu'`` and
    ``'array'`` (the pressure array goes out only for frames with all nine valid).
    """
    withheld = {'p0': 1, 'pl3': 1}
    counts = {leaf: 40 - withheld.get(leaf, 0) for leaf in leaves}
    return {**counts, 'imu': 39, 'array': 38}
