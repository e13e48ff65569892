"""Frames with a valid CRC but values the protocol cannot carry: refused, counted, survived."""

import binascii
import os
import time
import tty

from lateral_line_estimator.driver.protocol import (encode_binary, encode_csv, Frame,
                                                    frame_problem, IMU_INVALID_BIT, make_parser)
from lateral_line_estimator.driver.readings import readings_from_frame
from lateral_line_estimator.driver.serial_link import LinkSettings, SerialLink
import pytest


def good_frame(seq=1):
    return Frame(seq, seq * 20000, tuple(101325 + k for k in range(9)), (21.5,) * 9,
                 (0.1, -0.2, 9.807), (0.01, 0.02, -0.03), 0)


def csv_line(fields):
    """Return a CSV frame line with the given 29 fields and a correct CRC."""
    body = ','.join(fields).encode('ascii')
    return b'$' + body + f'*{binascii.crc_hqx(body, 0xFFFF):04X}\r\n'.encode('ascii')


def fields_of(frame):
    return encode_csv(frame)[1:].split(b'*')[0].decode().split(',')


def with_field(index, text, seq=1):
    fields = fields_of(good_frame(seq))
    fields[index] = text
    return csv_line(fields)


STATUS, SEQ, TIME, P0, T0, AX, GX = 28, 2, 3, 4, 13, 22, 25


@pytest.mark.parametrize('index, text, counter', [
    (STATUS, str(10 ** 30), 'field_errors'),      # more digits than a u16 can hold
    (P0, '9' * 330, 'field_errors'),              # the OverflowError of issue 19
    (P0, '1_0_1_3_2_5', 'field_errors'),          # int() accepts it, no encoder writes it
    (P0, ' 101325', 'field_errors'),
    (T0, 'nan', 'field_errors'),
    (AX, '1e308', 'field_errors'),
    (GX, '-1e300', 'field_errors'),
    (SEQ, '-1', 'field_errors'),
    (TIME, '-5', 'field_errors'),
    (STATUS, '70000', 'range_errors'),            # digits fine, value beyond u16
    (STATUS, str(1 << 12), 'range_errors'),       # a reserved status bit
    (SEQ, '65536', 'range_errors'),
    (TIME, '4294967296', 'range_errors'),
    (AX, '40.000', 'range_errors'),               # beyond the i16 field: +-32.767 m/s^2
    (T0, '400.00', 'range_errors'),
])
def test_csv_line_the_protocol_cannot_carry_is_refused_and_counted(index, text, counter):
    parser = make_parser('csv')
    frames = parser.feed(encode_csv(good_frame(0)) + with_field(index, text)
                         + encode_csv(good_frame(2)))
    assert [frame.seq for frame in frames] == [0, 2]
    counters = parser.counters.as_dict()
    assert counters[counter] == 1
    assert sum(counters[key] for key in ('field_errors', 'range_errors', 'crc_errors',
                                         'length_errors', 'version_errors')) == 1


def test_binary_frame_with_reserved_status_bits_is_refused():
    parser = make_parser('binary')
    refused = encode_binary(good_frame(1)._replace(status=1 << 15))
    frames = parser.feed(encode_binary(good_frame(0)) + refused + encode_binary(good_frame(2)))
    assert [frame.seq for frame in frames] == [0, 2]
    assert parser.counters.range_errors == 1 and parser.counters.crc_errors == 0


def test_frame_problem_names_the_field():
    assert frame_problem(good_frame()) == ''
    assert frame_problem(good_frame()._replace(status=10 ** 30)).startswith('status 1000')
    assert 'acceleration' in frame_problem(good_frame()._replace(accel_mps2=(1e308, 0, 0)))
    assert 'temperature' in frame_problem(good_frame()._replace(
        temperature_c=(float('nan'),) * 9))
    assert frame_problem(good_frame()._replace(seq=-1)).startswith('seq -1')


def test_readings_refuse_an_uncarriable_status_and_withhold_implausible_values():
    with pytest.raises(ValueError, match='status'):
        readings_from_frame(good_frame()._replace(status=10 ** 30))
    hot = good_frame()._replace(temperature_c=(21.5,) * 8 + (200.0,))
    readings = readings_from_frame(hot)
    assert list(readings.out_of_range) == [False] * 8 + [True]
    for accel in ((0.0, 0.0, 0.0), (1e308, 0.0, 0.0), (30.0, 30.0, 30.0),
                  (float('nan'), 0.0, 9.8)):
        readings = readings_from_frame(good_frame()._replace(accel_mps2=accel))
        assert not readings.imu_valid and readings.imu_out_of_range
        assert not readings.imu_board_flagged
    flagged = readings_from_frame(good_frame()._replace(status=IMU_INVALID_BIT))
    assert flagged.imu_board_flagged and not flagged.imu_out_of_range
    assert readings_from_frame(good_frame()).imu_valid


def test_baud_rate_beyond_any_uart_is_a_clear_error():
    for baud_rate in (4_000_000_000, 0, -9600, 9600.5, True):
        with pytest.raises(ValueError, match='baud_rate'):
            LinkSettings(port='/dev/null', baud_rate=baud_rate)


def test_an_unexpected_error_in_the_reader_is_counted_and_reading_goes_on():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    received, logged = [], []
    failures = iter([True])

    def clock_ns():
        # The first read's clock fails as nobody foresaw; every later one works.
        if next(failures, False):
            raise ArithmeticError('clock failed')
        return time.time_ns()

    link = SerialLink(LinkSettings(port=path, read_timeout_s=0.02),
                      lambda readings, stamp: received.append(readings.seq),
                      clock_ns=clock_ns, log=lambda level, text: logged.append((level, text)))
    link.start()
    try:
        deadline = time.monotonic() + 10
        while link.status()['port_state'] != 'open' and time.monotonic() < deadline:
            time.sleep(0.01)
        for seq in range(20):
            os.write(master, encode_binary(good_frame(seq)))
            time.sleep(0.01)
        while len(received) < 15 and time.monotonic() < deadline:
            time.sleep(0.01)
        status = link.status()
    finally:
        link.stop()
        os.close(master)
    assert status['reader_errors'] == 1 and len(received) >= 15
    assert [level for level, text in logged if 'reader error' in text] == ['error']
