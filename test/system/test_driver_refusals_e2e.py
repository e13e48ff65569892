"""
End to end: crafted valid-CRC frames on a real pseudo-terminal into the real serial_driver.

Issue 19: one CSV line with a status of 10**30 killed the reader thread for good. Here
such frames sit in the middle of a 50 Hz stream; the frames after them must still be
published, the refused ones never, and the diagnostics must count them.
"""

import binascii
import os
import subprocess
import sys
import time
import uuid

from lateral_line_estimator.driver.protocol import encode, encode_csv, Frame
from lateral_line_estimator.nodes.diagnostics import values_of
from support.driver_io import open_pty
from support.ros_graph import connected, wait_for


def frame(seq, accel=(0.1, -0.2, 9.807)):
    return Frame(seq, seq * 20000, tuple(100000 + 100 * k + seq for k in range(9)),
                 (21.5,) * 9, accel, (0.01, 0.02, -0.03), 0)


def crafted_csv(seq, index, text):
    """Return frame ``seq`` as a CSV line with field ``index`` replaced, CRC recomputed."""
    fields = encode_csv(frame(seq))[1:].split(b'*')[0].split(b',')
    fields[index] = text.encode()
    body = b','.join(fields)
    return b'$' + body + f'*{binascii.crc_hqx(body, 0xFFFF):04X}\r\n'.encode()


def stream(master, lines):
    for line in lines:
        os.write(master, line)
        time.sleep(0.02)


def test_csv_status_of_ten_to_the_thirty_does_not_stop_publishing(graph):
    master, path = open_pty()
    collector = graph.collector()
    driver = graph.driver(port=path, frame_format='csv', diagnostics_period_s=0.2)
    assert wait_for(lambda: connected(driver, collector))
    crafted = {10: crafted_csv(10, 28, str(10 ** 30)),       # status
               20: crafted_csv(20, 4, '9' * 330),             # a 330-digit pressure
               30: crafted_csv(30, 4, '1_0_1_3_2_5'),
               40: crafted_csv(40, 22, '1e308'),              # acceleration
               50: crafted_csv(50, 2, '-7')}                  # sequence number
    stream(master, [crafted.get(seq, encode(frame(seq), 'csv')) for seq in range(100)])
    assert wait_for(lambda: len(collector.pressure['p0']) >= 95)
    time.sleep(0.3)
    published = [round(m.fluid_pressure) - 100000 for m in collector.pressure['p0']]
    assert published == [seq for seq in range(100) if seq not in crafted]
    assert wait_for(lambda: collector.link_values().get('frames') == '95')
    values = collector.link_values()
    assert values['field_errors'] == '5' and values['reader_errors'] == '0'
    assert driver.link.status()['port_state'] == 'open'
    os.close(master)


def test_binary_imu_frame_of_zero_acceleration_is_withheld_and_counted(graph):
    master, path = open_pty()
    collector = graph.collector()
    driver = graph.driver(port=path, diagnostics_period_s=0.2)
    assert wait_for(lambda: connected(driver, collector))
    frames = [frame(seq) for seq in range(40)]
    frames[15] = frame(15, accel=(0.0, 0.0, 0.0))
    stream(master, [encode(item) for item in frames])
    assert wait_for(lambda: len(collector.pressure['p0']) == 40 and len(collector.imu) == 39)
    assert all(message.linear_acceleration.z == 9.807 for message in collector.imu)
    assert wait_for(lambda: values_of(collector.sensor_status()).get(
        'imu_withheld_out_of_range') == '1')
    os.close(master)


def test_driver_process_refuses_an_impossible_baud_rate_with_one_line():
    result = subprocess.run(
        [sys.executable, '-m', 'lateral_line_estimator.nodes.serial_driver', '--ros-args',
         '-r', f'__ns:=/t{uuid.uuid4().hex[:12]}', '-p', 'port:=/dev/null',
         '-p', 'baud_rate:=4000000000'],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'baud_rate must be from 50 to 12000000' in result.stderr
    assert 'Traceback' not in result.stderr
