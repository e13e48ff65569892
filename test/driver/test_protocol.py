"""The frame protocol: encoders, streaming parsers, counters, and their properties."""

import binascii
import random

from hypothesis import given, HealthCheck, settings, strategies as st
from lateral_line_estimator.driver.protocol import (BinaryFrameParser, CsvFrameParser, encode,
                                                    encode_binary, encode_csv, Frame, FRAME_BYTES,
                                                    make_parser, SYNC, VERSION)
import pytest

FORMATS = ('binary', 'csv')
PROPERTY_SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                             suppress_health_check=[HealthCheck.too_slow])


def make_frame(seq, rng=None):
    """Return a plausible frame whose values sit on the protocol's resolution."""
    rng = rng or random.Random(seq)
    return Frame(
        seq & 0xFFFF, (seq * 20000) & 0xFFFFFFFF,
        tuple(rng.randint(95000, 110000) for _ in range(9)),
        tuple(rng.randint(-1000, 4000) / 100 for _ in range(9)),
        tuple(rng.randint(-20000, 20000) / 1000 for _ in range(3)),
        tuple(rng.randint(-5000, 5000) / 1000 for _ in range(3)),
        rng.choice((0, 0, 0, 1 << rng.randrange(10))))


def frames_of(count, first=0):
    return [make_frame(first + i) for i in range(count)]


def parse_all(frame_format, chunks):
    parser = make_parser(frame_format)
    frames = []
    for chunk in chunks:
        frames.extend(parser.feed(chunk))
    return frames, parser.counters


def test_binary_frame_layout_and_crc():
    frame = make_frame(7)
    data = encode_binary(frame)
    assert len(data) == FRAME_BYTES == 80
    assert data[:2] == SYNC and data[2] == VERSION and data[3] == 74
    assert int.from_bytes(data[-2:], 'little') == binascii.crc_hqx(data[2:-2], 0xFFFF)


def test_documented_example_frame_decodes():
    # The worked example of docs/protocol.md, byte for byte.
    example = bytes.fromhex(
        'aa55014a2a0040420f00'
        'cd8b0100ea8b0100d88b0100c68b0100b48b0100d98b0100c78b0100b58b0100a38b0100'
        '5c085e08600862086408660868086a086c08'
        '64003200ab2632000000ceff0001'
        'a252')
    assert len(example) == FRAME_BYTES
    frames, counters = parse_all('binary', [example])
    assert frames == [Frame(
        42, 1000000,
        (101325, 101354, 101336, 101318, 101300, 101337, 101319, 101301, 101283),
        (21.4, 21.42, 21.44, 21.46, 21.48, 21.5, 21.52, 21.54, 21.56),
        (0.1, 0.05, 9.899), (0.05, 0.0, -0.05), 0x0100)]
    assert encode_binary(frames[0]) == example


@pytest.mark.parametrize('frame_format', FORMATS)
def test_round_trip_is_exact_on_the_resolution(frame_format):
    frames = frames_of(50)
    stream = b''.join(encode(f, frame_format) for f in frames)
    decoded, counters = parse_all(frame_format, [stream])
    assert decoded == frames
    assert counters.frames == 50 and counters.crc_errors == 0 and counters.resyncs == 0


def test_both_formats_decode_to_identical_frames():
    raw = Frame(3, 60000, (101325.4,) * 9, (20.004,) * 9, (0.0004, 0, 9.81), (0, 0, 0.0011))
    binary, _ = parse_all('binary', [encode_binary(raw)])
    csv, _ = parse_all('csv', [encode_csv(raw)])
    assert binary == csv
    assert binary[0].pressure_pa[0] == 101325 and binary[0].gyro_radps[2] == 0.001


def test_encoder_refuses_values_that_do_not_fit():
    with pytest.raises(ValueError, match='does not fit'):
        encode_binary(make_frame(1)._replace(pressure_pa=(-5,) * 9))
    with pytest.raises(ValueError):
        encode(make_frame(1), 'xml')


def test_counts_each_kind_of_rejection():
    good = [encode_binary(f) for f in frames_of(6)]
    bad_crc = bytearray(good[1])
    bad_crc[20] ^= 0x40
    bad_version = bytearray(good[2])
    bad_version[2] = 9
    bad_length = bytearray(good[3])
    bad_length[3] = 70
    stream = (b'\x00junk' + good[0] + bytes(bad_crc) + bytes(bad_version) + bytes(bad_length)
              + good[4] + good[5])
    frames, counters = parse_all('binary', [stream])
    assert [f.seq for f in frames] == [0, 4, 5]
    assert counters.crc_errors == 1
    assert counters.version_errors == 1
    assert counters.length_errors == 1
    assert counters.resyncs == 2  # the junk before frame 0, the rejects before frame 4
    assert counters.sequence_gaps == 1 and counters.dropped_frames == 3


def test_sequence_wraps_without_a_gap_and_counts_a_reset():
    frames = [make_frame(65534), make_frame(65535), make_frame(65536), make_frame(3)]
    _, counters = parse_all('binary', [b''.join(encode_binary(f) for f in frames)])
    assert counters.sequence_gaps == 1 and counters.dropped_frames == 2
    frames = [make_frame(100), make_frame(5)]
    _, counters = parse_all('binary', [b''.join(encode_binary(f) for f in frames)])
    assert counters.sequence_resets == 1 and counters.dropped_frames == 0


def test_garbage_without_sync_is_bounded_and_counted():
    parser = BinaryFrameParser()
    for _ in range(100):
        assert parser.feed(b'\x01' * 1000 + b'\xaa') == []
    assert len(parser._buffer) <= 1
    assert parser.counters.discarded_bytes >= 99_000
    assert parser.feed(encode_binary(make_frame(1)))[0].seq == 1
    csv = CsvFrameParser()
    assert csv.feed(b'x' * 10_000) == [] and len(csv._buffer) == 0


def test_csv_rejects_bad_checksum_and_field_count():
    line = encode_csv(make_frame(1))
    broken = line.replace(b',', b';', 1)
    short = b'$' + b'LL,1,2' + f'*{binascii.crc_hqx(b"LL,1,2", 0xFFFF):04X}\r\n'.encode()
    other_version = b'LL,7,2'
    other = b'$' + other_version + f'*{binascii.crc_hqx(other_version, 0xFFFF):04X}\n'.encode()
    frames, counters = parse_all('csv', [broken + short + other + line])
    assert [f.seq for f in frames] == [1]
    assert counters.crc_errors == 1 and counters.length_errors == 1
    assert counters.version_errors == 1


def test_reset_forgets_partial_frame_and_sequence():
    parser = BinaryFrameParser()
    data = encode_binary(make_frame(10))
    parser.feed(encode_binary(make_frame(9)) + data[:40])
    parser.reset()
    assert parser.feed(encode_binary(make_frame(50)))[0].seq == 50
    assert parser.counters.dropped_frames == 0


def split_at(data, cuts):
    points = sorted({cut % (len(data) + 1) for cut in cuts})
    return [data[a:b] for a, b in zip([0, *points], [*points, len(data)])]


@PROPERTY_SETTINGS
@given(frame_format=st.sampled_from(FORMATS), count=st.integers(1, 30),
       cuts=st.lists(st.integers(0, 10_000), max_size=40))
def test_arbitrary_chunking_gives_the_same_frames(frame_format, count, cuts):
    frames = frames_of(count)
    data = b''.join(encode(f, frame_format) for f in frames)
    decoded, counters = parse_all(frame_format, split_at(data, cuts))
    assert decoded == frames
    assert counters.discarded_bytes == 0


CORRUPTION = st.lists(st.tuples(st.sampled_from(('flip', 'insert', 'delete')),
                                st.integers(0, 10_000), st.integers(1, 255)), max_size=12)


def corrupt(encoded, edits):
    """Apply edits to the concatenated frames; return (stream, indices of untouched frames)."""
    data = bytearray(b''.join(encoded))
    bounds = []
    start = 0
    for chunk in encoded:
        bounds.append((start, start + len(chunk)))
        start += len(chunk)
    touched = set()
    # Apply from the back so the offsets of the edits still to come stay meaningful.
    placed = sorted(((where % len(data), kind, value) for kind, where, value in edits),
                    reverse=True)
    for offset, kind, value in placed:
        touched.update(i for i, (a, b) in enumerate(bounds) if a <= offset < b
                       or (kind == 'insert' and offset == b))
        if kind == 'flip':
            data[offset] ^= value
        elif kind == 'insert':
            data[offset:offset] = bytes([value, SYNC[0], SYNC[1]][:1 + value % 3])
        else:
            del data[offset]
    return bytes(data), [i for i in range(len(encoded)) if i not in touched]


@PROPERTY_SETTINGS
@given(frame_format=st.sampled_from(FORMATS), count=st.integers(1, 25), edits=CORRUPTION,
       cuts=st.lists(st.integers(0, 10_000), max_size=10))
def test_corruption_yields_only_sent_frames_and_every_untouched_one(frame_format, count,
                                                                    edits, cuts):
    frames = frames_of(count)
    stream, untouched = corrupt([encode(f, frame_format) for f in frames], edits)
    decoded, counters = parse_all(frame_format, split_at(stream, cuts))
    sent = set(frames)
    assert all(frame in sent for frame in decoded)
    decoded_seqs = [frame.seq for frame in decoded]
    assert decoded_seqs == sorted(decoded_seqs)
    assert {frames[i].seq for i in untouched} <= set(decoded_seqs)
    assert counters.frames == len(decoded)
