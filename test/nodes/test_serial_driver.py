"""The serial_driver node on a real pseudo-terminal and a real ROS graph (no simulator)."""

import os
from pathlib import Path
import subprocess
import sys
import time
import uuid

from diagnostic_msgs.msg import DiagnosticStatus
from lateral_line_estimator.driver.protocol import encode
from lateral_line_estimator.nodes.diagnostics import diagnostic_array, values_of
from lateral_line_estimator.nodes.serial_driver import PARAMETERS
import pytest
import rclpy
import rclpy.time
from support.driver_io import (frames_with_faults, open_pty,
                               published_counts_with_faults, sample_frame)
from support.ros_graph import connected, wait_for
import yaml


def test_publishes_every_frame_with_one_stamp_and_withholds_invalid_readings(graph):
    master, path = open_pty()
    collector = graph.collector()
    driver = graph.driver(port=path, frame_id_prefix='ll/', imu_frame_id='ll/imu',
                          diagnostics_period_s=0.2)
    assert wait_for(lambda: connected(driver, collector))
    frames = frames_with_faults()  # PL3 flagged at 10, P0 out of range at 20, IMU at 30
    for frame in frames:
        os.write(master, encode(frame))
        time.sleep(0.02)
    expected = published_counts_with_faults(collector.pressure)
    assert wait_for(lambda: collector.counts() == expected), collector.counts()
    p0 = collector.pressure['p0']
    assert [m.fluid_pressure for m in p0] == [
        float(f.pressure_pa[0]) for f in frames if f.seq != 20]
    assert len(collector.pressure['pl3']) == 39
    assert len(collector.arrays) == 38
    assert collector.arrays[0].data.tolist() == [float(p) for p in frames[0].pressure_pa]
    assert collector.arrays[0].layout.dim[0].label == 'P0,PL1,PL2,PL3,PL4,PR1,PR2,PR3,PR4'
    # The nine messages and the IMU of one frame share one stamp; stamps increase.
    stamps = {leaf: [(m.header.stamp.sec, m.header.stamp.nanosec) for m in messages]
              for leaf, messages in collector.pressure.items()}
    imu_stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in collector.imu]
    pl1 = stamps['pl1']
    assert len(pl1) == 40 and sorted(set(pl1)) == pl1
    assert stamps['p0'] == pl1[:20] + pl1[21:]
    assert stamps['pl3'] == pl1[:10] + pl1[11:]
    assert imu_stamps == pl1[:30] + pl1[31:]
    assert all(stamps[leaf] == pl1 for leaf in ('pl2', 'pl4', 'pr1', 'pr2', 'pr3', 'pr4'))
    assert p0[0].header.frame_id == 'll/p0' and p0[0].variance == pytest.approx(1.44)
    imu = collector.imu[0]
    assert imu.header.frame_id == 'll/imu' and imu.orientation_covariance[0] == -1.0
    assert (imu.linear_acceleration.z, imu.angular_velocity.y) == (9.807, 0.02)
    assert len(collector.imu) == 39
    assert wait_for(lambda: collector.link_values().get('frames') == '40')
    values = collector.link_values()
    assert values['port_state'] == 'open' and values['crc_errors'] == '0'
    sensors = collector.sensor_status()
    assert 'PL3:1' in values_of(sensors)['withheld_board_flagged']
    assert 'P0:1' in values_of(sensors)['withheld_out_of_range']
    assert values_of(sensors)['imu_invalid_frames'] == '1'
    os.close(master)


def test_missing_port_is_reported_and_publishing_starts_when_it_appears(graph, tmp_path):
    link = tmp_path / 'board'
    collector = graph.collector()
    driver = graph.driver(port=str(link), reconnect_period_s=0.2, diagnostics_period_s=0.2)
    assert wait_for(lambda: collector.link_values().get('port_state') == 'waiting for port')
    status = [s for s in collector.diagnostics[-1].status if s.name.endswith('serial link')][0]
    assert status.level == b'\x02'
    master, path = open_pty()
    link.symlink_to(path)
    assert wait_for(lambda: connected(driver, collector))
    for seq in range(5):
        os.write(master, encode(sample_frame(seq)))
        time.sleep(0.02)
    assert wait_for(lambda: len(collector.pressure['pr2']) == 5)
    # The cable goes: the device vanishes, a new one appears at the same link.
    os.close(master)
    link.unlink()
    assert wait_for(lambda: driver.link.status()['port_state'] == 'waiting for port')
    master, path = open_pty()
    link.symlink_to(path)
    assert wait_for(lambda: connected(driver, collector))
    for seq in range(5, 10):
        os.write(master, encode(sample_frame(seq)))
        time.sleep(0.02)
    assert wait_for(lambda: len(collector.pressure['pr2']) == 10)
    assert driver.link.status()['reconnects'] == 1
    os.close(master)


def test_csv_frames_and_receive_stamps(graph):
    master, path = open_pty()
    collector = graph.collector()
    driver = graph.driver(port=path, frame_format='csv', timestamp_mode='receive')
    assert wait_for(lambda: connected(driver, collector))
    # Garbage and a broken line between valid ones must not stop the stream.
    os.write(master, b'boot banner\r\n' + encode(sample_frame(0), 'csv')
             + encode(sample_frame(1), 'csv')[:-10] + b'\r\n' + encode(sample_frame(2), 'csv'))
    assert wait_for(lambda: len(collector.pressure['pl4']) == 2)
    assert [m.fluid_pressure for m in collector.pressure['pl4']] == [100400.0, 100402.0]
    status = driver.link.status()
    assert status['crc_errors'] == 1 and status['dropped_frames'] == 1
    os.close(master)


def test_bad_parameter_is_refused(graph):
    with pytest.raises(ValueError, match='frame_format'):
        graph.driver(port='/dev/null', frame_format='xml')


def test_params_yaml_holds_every_parameter_with_its_default(graph):
    params = yaml.safe_load((Path(__file__).parents[2] / 'config' / 'params.yaml').read_text())
    defaults = params['/**/serial_driver']['ros__parameters']
    assert defaults == {item.name: item.default for item in PARAMETERS}
    driver = graph.driver(port='/nonexistent/port')
    for item in PARAMETERS:
        descriptor = driver.describe_parameter(item.name)
        assert descriptor.description and descriptor.read_only == (not item.runtime)


def test_node_process_refuses_a_bad_parameter_with_one_line():
    result = subprocess.run(
        [sys.executable, '-m', 'lateral_line_estimator.nodes.serial_driver', '--ros-args',
         '-r', f'__ns:=/t{uuid.uuid4().hex[:12]}', '-p', 'timestamp_mode:=gps'],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'timestamp_mode' in result.stderr and 'Traceback' not in result.stderr


def test_diagnostics_helper_builds_statuses_from_dicts():
    stamp = rclpy.time.Time(nanoseconds=1_500_000_000).to_msg()
    array = diagnostic_array(stamp, [
        {'name': 'a', 'level': 'WARN', 'message': 'm', 'values': {'rate_hz': 49.98765432}},
        {'name': 'b', 'level': 2, 'hardware_id': '/dev/x'}])
    assert array.header.stamp.sec == 1 and array.header.stamp.nanosec == 500_000_000
    first, second = array.status
    assert first.level == DiagnosticStatus.WARN and values_of(first) == {'rate_hz': '49.9877'}
    assert second.level == DiagnosticStatus.ERROR and second.hardware_id == '/dev/x'
    with pytest.raises(KeyError):
        diagnostic_array(stamp, [{'name': 'c', 'level': 'FINE'}])
