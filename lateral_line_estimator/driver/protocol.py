"""
The STM32 frame protocol: the frame type, its binary and CSV-line encoders, and parsers.

docs/protocol.md documents both formats byte by byte. A binary frame is 80 bytes,
little-endian::

    sync 0xAA 0x55 | version u8 | payload length u8 (74) | seq u16 | mcu_time_us u32 |
    9 x pressure u32 (Pa) | 9 x temperature i16 (0.01 degC) |
    accel 3 x i16 (0.001 m/s^2) | gyro 3 x i16 (0.001 rad/s) | status u16 | CRC-16 u16

The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, what ``binascii.crc_hqx``
computes) over every byte after the sync word and before the CRC. The parsers accept
arbitrary chunks of bytes, return the complete valid frames in order, resynchronise on
the next sync after any corruption and count what they rejected.
"""

import binascii
from dataclasses import asdict, dataclass
import numbers
import re
import struct
from typing import NamedTuple

from lateral_line_estimator.layout import SENSORS

SYNC = b'\xaa\x55'
VERSION = 1
N_SENSORS = len(SENSORS)
#: Status bit set by the board when its IMU reading is invalid; bit k < 9 flags sensor k.
IMU_INVALID_BIT = 1 << N_SENSORS
#: Scale factors: one count of the integer fields in SI units.
PRESSURE_PA_PER_COUNT = 1
TEMPERATURE_COUNTS_PER_C = 100
ACCEL_COUNTS_PER_MPS2 = 1000
GYRO_COUNTS_PER_RADPS = 1000
FRAME_FORMATS = ('binary', 'csv')
#: Status bits a version-1 frame may set: nine sensors and the IMU; bits 10..15 are
#: reserved and must be 0.
STATUS_BITS = (1 << (N_SENSORS + 1)) - 1
_U16_MAX = 0xFFFF
_U32_MAX = 0xFFFFFFFF
_I16_RANGE = (-0x8000, 0x7FFF)

_FRAME = struct.Struct(f'<2sBBHI{N_SENSORS}I{N_SENSORS}h6hHH')
FRAME_BYTES = _FRAME.size
#: Bytes from the sequence number through the status word.
PAYLOAD_BYTES = FRAME_BYTES - 6
_CRC_END = FRAME_BYTES - 2
_TEMPERATURES = slice(5 + N_SENSORS, 5 + 2 * N_SENSORS)

CSV_START = b'$LL'
_CSV_FIELDS = 4 + 2 * N_SENSORS + 6 + 1
#: A CSV line longer than this without a newline is garbage; it bounds the buffer.
_CSV_MAX_LINE = 512
#: What a CSV field may look like: plain decimal digits, as the encoder writes them, with
#: at most as many digits as the binary field can carry. Python's ``int`` and ``float``
#: also take '1_0', ' 7', 'nan', '1e308' and 330-digit numbers; none of them is a frame.
_CSV_UNSIGNED = re.compile(rb'[0-9]{1,10}')
_CSV_DECIMAL = re.compile(rb'-?[0-9]{1,5}(\.[0-9]{1,6})?')


class Frame(NamedTuple):
    """
    One sample of the board, in SI units.

    ``seq`` counts frames modulo 2^16; ``mcu_time_us`` is the board's clock in
    microseconds modulo 2^32; ``pressure_pa`` nine compensated absolute pressures (Pa)
    and ``temperature_c`` nine temperatures (degC) in ``layout.SENSORS`` order;
    ``accel_mps2`` specific force (m/s^2) and ``gyro_radps`` angular rate (rad/s) in
    body axes; ``status`` bit k set means the board flags sensor k invalid, bit 9 the IMU.
    """

    seq: int
    mcu_time_us: int
    pressure_pa: tuple
    temperature_c: tuple
    accel_mps2: tuple
    gyro_radps: tuple
    status: int = 0


def _outside(values, scale, low, high):
    """Return True if a value is not finite or its wire count lies outside [low, high]."""
    for value in values:
        try:
            count = float(value) * scale
        except (TypeError, ValueError, OverflowError):
            return True
        # A non-finite count fails both comparisons; the rounding matches the encoder's.
        if not (low - 0.5 <= count < high + 0.5):
            return True
    return False


def _short(value):
    """Return ``repr(value)`` cut to 20 characters: a 330-digit number fits one log line."""
    text = repr(value)
    return text if len(text) <= 20 else text[:17] + '...'


def frame_problem(frame, measurements=True):
    """
    Return why ``frame`` holds a value a version-1 frame cannot carry, or '' if none.

    The ranges are those of the binary fields (docs/protocol.md): seq u16,
    mcu_time_us u32, pressures u32 counts, temperatures, accelerations and angular rates
    i16 counts, status bits 0..9 only (10..15 are reserved). Values must be finite and
    seq, time and status integers. ``measurements`` False checks the counts of values
    and the integer fields only (seq, time, status), what a conversion needs.
    """
    if len(frame.pressure_pa) != N_SENSORS or len(frame.temperature_c) != N_SENSORS \
            or len(frame.accel_mps2) != 3 or len(frame.gyro_radps) != 3:
        return 'wrong number of values'
    for name, value, high in (('seq', frame.seq, _U16_MAX),
                              ('mcu_time_us', frame.mcu_time_us, _U32_MAX),
                              ('status', frame.status, STATUS_BITS)):
        if not (isinstance(value, numbers.Integral) and 0 <= value <= high):
            return f'{name} {_short(value)} outside 0..{high}'
    if not measurements:
        return ''
    for name, values, scale, low, high in (
            ('pressure', frame.pressure_pa, 1 / PRESSURE_PA_PER_COUNT, 0, _U32_MAX),
            ('temperature', frame.temperature_c, TEMPERATURE_COUNTS_PER_C, *_I16_RANGE),
            ('acceleration', frame.accel_mps2, ACCEL_COUNTS_PER_MPS2, *_I16_RANGE),
            ('angular rate', frame.gyro_radps, GYRO_COUNTS_PER_RADPS, *_I16_RANGE)):
        if _outside(values, scale, low, high):
            return f'{name} outside the protocol range'
    return ''


def _counts(values, scale):
    return [int(round(value * scale)) for value in values]


def _integer_fields(frame):
    """Return the frame's integer fields in wire order (seq .. status)."""
    if len(frame.pressure_pa) != N_SENSORS or len(frame.temperature_c) != N_SENSORS:
        raise ValueError(f'a frame carries {N_SENSORS} pressures and temperatures')
    if len(frame.accel_mps2) != 3 or len(frame.gyro_radps) != 3:
        raise ValueError('a frame carries 3 accelerations and 3 angular rates')
    return [frame.seq & 0xFFFF, frame.mcu_time_us & 0xFFFFFFFF,
            *_counts(frame.pressure_pa, 1 / PRESSURE_PA_PER_COUNT),
            *_counts(frame.temperature_c, TEMPERATURE_COUNTS_PER_C),
            *_counts(frame.accel_mps2, ACCEL_COUNTS_PER_MPS2),
            *_counts(frame.gyro_radps, GYRO_COUNTS_PER_RADPS),
            frame.status]


def encode_binary(frame):
    """Return the 80-byte binary frame; ``ValueError`` if a value does not fit its field."""
    try:
        body = _FRAME.pack(SYNC, VERSION, PAYLOAD_BYTES, *_integer_fields(frame), 0)
    except (struct.error, OverflowError) as error:
        raise ValueError(f'frame {frame.seq} does not fit the binary format: {error}') from None
    crc = binascii.crc_hqx(body[2:_CRC_END], 0xFFFF)
    return body[:_CRC_END] + crc.to_bytes(2, 'little')


def encode_csv(frame):
    """
    Return the frame as one CSV line (ASCII, ending in CR LF).

    ``$LL,version,seq,mcu_time_us,9 pressures,9 temperatures,ax,ay,az,gx,gy,gz,status*CRC``
    with the values at the binary format's resolution, so both formats decode to
    identical frames, and the CRC-16 in four hex digits over the bytes between ``$``
    and ``*``.
    """
    fields = _integer_fields(frame)
    seq, time_us = fields[:2]
    pressures = fields[2:2 + N_SENSORS]
    temperatures = fields[2 + N_SENSORS:2 + 2 * N_SENSORS]
    imu = fields[2 + 2 * N_SENSORS:-1]
    text = ','.join([
        CSV_START[1:].decode(), str(VERSION), str(seq), str(time_us),
        *(str(p) for p in pressures),
        *(f'{t / TEMPERATURE_COUNTS_PER_C:.2f}' for t in temperatures),
        *(f'{a / ACCEL_COUNTS_PER_MPS2:.3f}' for a in imu[:3]),
        *(f'{g / GYRO_COUNTS_PER_RADPS:.3f}' for g in imu[3:]),
        str(fields[-1])]).encode('ascii')
    return b'$' + text + f'*{binascii.crc_hqx(text, 0xFFFF):04X}\r\n'.encode('ascii')


def encode(frame, frame_format='binary'):
    """Return the frame's bytes in ``frame_format`` ('binary' or 'csv')."""
    if frame_format == 'binary':
        return encode_binary(frame)
    if frame_format == 'csv':
        return encode_csv(frame)
    raise ValueError(f'unknown frame format {frame_format!r}; known: {FRAME_FORMATS}')


@dataclass
class ParserCounters:
    """
    What a parser saw, cumulative.

    ``resyncs`` counts the times it had to skip bytes (``discarded_bytes`` in all) to
    find the next valid frame; ``crc_errors``, ``length_errors`` and ``version_errors``
    count rejected frame candidates; ``field_errors`` CSV lines with a valid CRC whose
    fields are not plain numbers of the protocol's form (``1_0``, ``nan``, 330 digits);
    ``range_errors`` frames with a valid CRC holding a value the protocol cannot carry
    (:func:`frame_problem`: a status of 10**30, a negative sequence number, an
    acceleration of 1e308, reserved status bits); ``sequence_gaps`` counts jumps in the sequence
    number and ``dropped_frames`` the frames missing in them; ``sequence_resets``
    counts backward jumps (a board restart or a repeated frame).
    """

    frames: int = 0
    bytes_received: int = 0
    discarded_bytes: int = 0
    resyncs: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    version_errors: int = 0
    field_errors: int = 0
    range_errors: int = 0
    sequence_gaps: int = 0
    dropped_frames: int = 0
    sequence_resets: int = 0

    def as_dict(self):
        """Return the counters as a plain dict."""
        return asdict(self)


class _FrameParser:
    """Buffering, resync bookkeeping and sequence tracking shared by both formats."""

    def __init__(self):
        self.counters = ParserCounters()
        self._buffer = b''
        self._last_seq = None
        self._skipping = False

    def reset(self):
        """Forget buffered bytes and the last sequence number (after a reconnect)."""
        self._buffer = b''
        self._last_seq = None
        self._skipping = False

    def _discard(self, count):
        if count > 0:
            self.counters.discarded_bytes += count
            self._skipping = True

    def _checked(self, frame):
        """Return ``frame`` if the protocol can carry its values, else count it, None."""
        if frame_problem(frame):
            self.counters.range_errors += 1
            return None
        return frame

    def _accept(self, frame):
        counters = self.counters
        counters.frames += 1
        if self._skipping:
            counters.resyncs += 1
            self._skipping = False
        if self._last_seq is not None:
            gap = (frame.seq - self._last_seq - 1) & 0xFFFF
            if gap >= 0x8000:
                counters.sequence_resets += 1
            elif gap:
                counters.sequence_gaps += 1
                counters.dropped_frames += gap
        self._last_seq = frame.seq


class BinaryFrameParser(_FrameParser):
    """Streaming parser of binary frames: ``feed(chunk) -> [Frame, ...]``."""

    def feed(self, data):
        """Consume a chunk of bytes (split anywhere); return the complete valid frames."""
        counters = self.counters
        counters.bytes_received += len(data)
        buffer = self._buffer + bytes(data) if self._buffer else bytes(data)
        size = len(buffer)
        frames = []
        position = 0
        while True:
            start = buffer.find(SYNC, position)
            if start < 0:
                # A trailing first sync byte may begin the next frame.
                keep = size - 1 if size > position and buffer[-1] == SYNC[0] else size
                self._discard(keep - position)
                position = keep
                break
            self._discard(start - position)
            if size - start < 4:
                position = start
                break
            if buffer[start + 2] != VERSION:
                counters.version_errors += 1
                self._discard(1)
                position = start + 1
                continue
            if buffer[start + 3] != PAYLOAD_BYTES:
                counters.length_errors += 1
                self._discard(1)
                position = start + 1
                continue
            end = start + FRAME_BYTES
            if end > size:
                position = start
                break
            if binascii.crc_hqx(buffer[start + 2:end - 2], 0xFFFF) != (
                    buffer[end - 2] | buffer[end - 1] << 8):
                counters.crc_errors += 1
                self._discard(1)
                position = start + 1
                continue
            fields = _FRAME.unpack_from(buffer, start)
            frame = Frame(
                fields[3], fields[4], fields[5:5 + N_SENSORS],
                tuple(t / TEMPERATURE_COUNTS_PER_C for t in fields[_TEMPERATURES]),
                (fields[-8] / ACCEL_COUNTS_PER_MPS2, fields[-7] / ACCEL_COUNTS_PER_MPS2,
                 fields[-6] / ACCEL_COUNTS_PER_MPS2),
                (fields[-5] / GYRO_COUNTS_PER_RADPS, fields[-4] / GYRO_COUNTS_PER_RADPS,
                 fields[-3] / GYRO_COUNTS_PER_RADPS),
                fields[-2])
            position = end
            if self._checked(frame) is None:
                # Reserved status bits: a valid CRC from a board this parser does not know.
                self._discard(FRAME_BYTES)
                continue
            self._accept(frame)
            frames.append(frame)
        self._buffer = buffer[position:]
        return frames


class CsvFrameParser(_FrameParser):
    """Streaming parser of CSV-line frames: ``feed(chunk) -> [Frame, ...]``."""

    def feed(self, data):
        """Consume a chunk of bytes (split anywhere); return the complete valid frames."""
        self.counters.bytes_received += len(data)
        buffer = self._buffer + bytes(data)
        *lines, rest = buffer.split(b'\n')
        if len(rest) > _CSV_MAX_LINE:
            self._discard(len(rest))
            rest = b''
        self._buffer = rest
        frames = []
        for line in lines:
            frame = self._parse_line(line)
            if frame is not None:
                self._accept(frame)
                frames.append(frame)
        return frames

    def _parse_line(self, line):
        counters = self.counters
        start = line.find(CSV_START)
        if start < 0:
            self._discard(len(line) + 1)
            return None
        self._discard(start)
        body, star, crc_text = line[start + 1:].rstrip(b'\r').rpartition(b'*')
        try:
            crc_ok = star and int(crc_text, 16) == binascii.crc_hqx(body, 0xFFFF)
        except ValueError:
            crc_ok = False
        if not crc_ok:
            counters.crc_errors += 1
            self._discard(len(line) + 1 - start)
            return None
        fields = body.split(b',')
        if len(fields) > 1 and fields[1] != str(VERSION).encode():
            counters.version_errors += 1
            self._discard(len(line) + 1 - start)
            return None
        if len(fields) != _CSV_FIELDS:
            counters.length_errors += 1
            self._discard(len(line) + 1 - start)
            return None
        unsigned = fields[2:4 + N_SENSORS] + fields[-1:]
        decimal = fields[4 + N_SENSORS:-1]
        if not (all(_CSV_UNSIGNED.fullmatch(field) for field in unsigned)
                and all(_CSV_DECIMAL.fullmatch(field) for field in decimal)):
            # A valid CRC but fields no encoder of this protocol writes: a broken board.
            counters.field_errors += 1
            self._discard(len(line) + 1 - start)
            return None
        numbers = [float(field) for field in decimal]
        frame = self._checked(Frame(
            int(fields[2]), int(fields[3]), tuple(int(field) for field in fields[4:4 + N_SENSORS]),
            tuple(numbers[:N_SENSORS]), tuple(numbers[N_SENSORS:N_SENSORS + 3]),
            tuple(numbers[N_SENSORS + 3:]), int(fields[-1])))
        if frame is None:
            self._discard(len(line) + 1 - start)
        return frame


def make_parser(frame_format='binary'):
    """Return a new streaming parser for ``frame_format`` ('binary' or 'csv')."""
    if frame_format == 'binary':
        return BinaryFrameParser()
    if frame_format == 'csv':
        return CsvFrameParser()
    raise ValueError(f'unknown frame format {frame_format!r}; known: {FRAME_FORMATS}')
