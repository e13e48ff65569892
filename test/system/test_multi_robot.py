"""
Two followers on one DDS domain, each in its own namespace, keep their topics apart.

Each follower is the real chain as separate processes started from the console scripts
with config/params.yaml: virtual_stm32 on a pseudo-terminal -> serial_driver ->
estimator (a small test bundle). :class:`Followers` is shared with the system fault
tests.
"""

import os
from pathlib import Path
import re
import sys

from lateral_line_estimator.offline.stack import ChildProcess, ros_environment
import numpy as np
from support.followers import Followers, LEAD_IN_S, YAW_RAD

CONTROLLER_DOC = Path(__file__).resolve().parents[2] / 'docs' / 'controllers.md'


def documented_subscriber():
    """Return the Python example of docs/controllers.md (its one python block)."""
    blocks = re.findall(r'```python\n(.*?)```', CONTROLLER_DOC.read_text(), re.S)
    assert len(blocks) == 1
    return blocks[0]


def printed_yaw_deg(log_text):
    """Return the yaw values (deg) the documented listener printed, in order."""
    return [float(value) for value in re.findall(r'^yaw ([+-][0-9.]+) deg', log_text, re.M)]


def test_two_followers_in_two_namespaces_keep_their_estimates_apart(tmp_path, small_bundle):
    followers = Followers(tmp_path, small_bundle, ('follower1', 'follower2'))
    example = tmp_path / 'yaw_listener.py'
    example.write_text(documented_subscriber())
    listener = None
    try:
        followers.start({'follower1': ['--state', f'alpha={YAW_RAD}', '--seed', '1'],
                         'follower2': ['--state', f'alpha={-YAW_RAD}', '--seed', '2']})
        # The controller docs' example, run the way they say, on follower1 only.
        listener = ChildProcess(
            'yaw_listener', [sys.executable, example, '--ros-args', '-r',
                             f"__ns:={followers.namespaces['follower1']}"],
            ros_environment(os.environ['ROS_DOMAIN_ID']), tmp_path / 'yaw_listener.log')
        # Until it has printed well over 2 s: its start and discovery take their time.
        followers.run_for(LEAD_IN_S + 6.0,
                          until=lambda: len(printed_yaw_deg(listener.log_text())) > 150)
    finally:
        if listener is not None:
            assert listener.stop() == 0, listener.log_text()
        codes = followers.close()
    assert all(code == 0 for stack in codes.values() for code in stack.values()), (
        codes, followers.logs_of_failures(codes))
    flow_s = LEAD_IN_S + 2.0  # past the tare, the smoothing and the median's window
    for name, yaw in (('follower1', YAW_RAD), ('follower2', -YAW_RAD)):
        times, _ = followers.series(name, 'alpha')
        # One estimate per frame of its own board (50 Hz), not of both boards (100 Hz).
        steady = (times > flow_s) & (times < times.max() - 0.5)
        rate_hz = steady.sum() / (times[steady].max() - times[steady].min())
        assert 40.0 < rate_hz < 55.0, (name, rate_hz)
        alpha = followers.window(name, 'alpha', flow_s)
        assert np.isfinite(alpha).mean() > 0.9, name
        # Each namespace follows its own board's yaw: opposite signs, each near its truth.
        assert abs(np.nanmedian(alpha) - yaw) < 0.12, (name, np.nanmedian(alpha))
        assert np.all(np.sign(alpha[np.isfinite(alpha)]) == np.sign(yaw)), name
    # The documented listener printed follower1's yaw (about +20 deg), never follower2's.
    printed = printed_yaw_deg(listener.log_text())
    assert len(printed) > 150, listener.log_text()[-2000:]
    # Its first lines come from the warm-up after the tare, when yaw is still near 0 and may
    # print -0.1; its last 100 lines (the run's last 2 s at 50 Hz) are all past flow_s.
    steady_printed = printed[-100:]
    assert abs(np.median(steady_printed) - np.degrees(YAW_RAD)) < 7.0, steady_printed
    assert min(steady_printed) > 0, steady_printed
