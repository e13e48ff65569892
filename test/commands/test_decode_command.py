"""``lateral-line decode``: a raw capture to one text line per frame, counters to stderr."""

import argparse
import csv
import io
import json

from lateral_line_estimator import cli
from lateral_line_estimator.commands import decode
from lateral_line_estimator.driver.protocol import encode, Frame
import pytest


def run_decode(argv):
    parser = argparse.ArgumentParser()
    decode.register(parser.add_subparsers())
    args = parser.parse_args(['decode', *argv])
    return args.func(args)


def frames(count):
    return [Frame(seq, 20000 * seq, tuple(101325 + seq + k for k in range(9)),
                  (20.25,) * 9, (0.0, 0.125, 9.806), (0.001, -0.002, 0.0), seq % 2)
            for seq in range(count)]


@pytest.mark.parametrize('frame_format', ['binary', 'csv'])
def test_decodes_every_field_and_reports_counters(tmp_path, capsys, frame_format):
    sent = frames(20)
    data = [encode(frame, frame_format) for frame in sent]
    data[5] = data[5][:30] + bytes([data[5][30] ^ 0x10]) + data[5][31:]
    capture = tmp_path / 'capture.bin'
    capture.write_bytes(b'\x13garbage' + b''.join(data))
    assert run_decode([str(capture), '--frame-format', frame_format]) == 0
    out, err = capsys.readouterr()
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [int(row['seq']) for row in rows] == [f.seq for f in sent if f.seq != 5]
    row = rows[3]
    assert float(row['PL2_pa']) == 101325 + 3 + 2
    assert float(row['PR4_c']) == 20.25 and float(row['ay_mps2']) == 0.125
    assert float(row['gy_radps']) == -0.002 and row['status'] == '1'
    assert 'crc_errors: 1' in err and 'sequence_gaps: 1' in err
    assert 'dropped_frames: 1' in err and 'frames: 19' in err


def test_jsonl_output_round_trips_the_frames(tmp_path, capsys):
    sent = frames(3)
    capture = tmp_path / 'capture.bin'
    capture.write_bytes(b''.join(encode(frame) for frame in sent))
    run_decode([str(capture), '--format', 'jsonl'])
    lines = capsys.readouterr().out.splitlines()
    decoded = [json.loads(line) for line in lines]
    assert [Frame(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
            for d in decoded] == sent


def test_through_the_lateral_line_command(tmp_path, capsys):
    capture = tmp_path / 'capture.bin'
    capture.write_bytes(b''.join(encode(frame) for frame in frames(4)))
    assert cli.main(['decode', str(capture)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 1 + 4
    assert cli.main(['decode', str(tmp_path / 'missing.bin')]) == 1
    out, err = capsys.readouterr()
    assert out == '' and 'No such file' in err
