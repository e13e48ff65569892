"""
Flume sessions recorded as bags, turned into a dataset to train on or to compare.

A lab that trains on its own flume records its sessions on the robot: the driver's
topics (per sensor or the whole frame) and the rig's ground truth on
``ground_truth/relative_states`` and ``ground_truth/flow_on`` (docs/bags.md), or
simulates them with ``lateral-line record``. :func:`bag_rows` turns one bag into dataset
rows (docs/datasets.md) by the robot's own path: the bag's frames as the
estimator node gets them (:class:`~lateral_line_estimator.offline.bag_evaluation.BagFrames`),
a faster rig's averaged to the pretreatment's rate as the estimator averages them
(:class:`~lateral_line_estimator.estimation.decimation.FrameDecimator`), then the batch
pretreatment ``pretreat_recording`` tared on the bag's first ``tare_samples`` samples,
its still-water lead-in, as the node tares at start.

Rows are the frames with the flow on, at least ``warmup_s`` after the flow started, the
true states changed, or frames were lost: the wake, the smoothing and the attitude
filter need that long to settle. Each stretch between such events is one recording, the
unit the grouped cross-validation holds out. :func:`join_rows` numbers the recordings of
several bags in one file; :func:`swept_state` names the study experiment a
one-at-a-time session belongs to.
"""

from dataclasses import dataclass, replace

from lateral_line_estimator.estimation.decimation import FrameDecimator
from lateral_line_estimator.estimation.pretreatment import (pretreat_recording,
                                                            PretreatmentSettings)
from lateral_line_estimator.estimation.sample_rate import RATE_TOLERANCE
from lateral_line_estimator.estimation.settings import DEFAULTS
from lateral_line_estimator.layout import off_nominal, STATES
from lateral_line_estimator.offline.bag_evaluation import BagFrames
from lateral_line_estimator.offline.bagio import BagReader
import numpy as np

#: Frame intervals, in sample periods, that are one sample: a longer one lost frames.
_ONE_PERIOD = (0.5, 1.5)


@dataclass(frozen=True)
class BagRows:
    """
    The dataset rows of one bag (docs/datasets.md, joint protocol).

    ``values`` (n, 7) the true states in ``layout.STATES`` order, SI; ``recording`` (n,)
    and ``sample`` (n,) the recording of each row and its index in it, consecutive;
    ``hpv`` (n, 9) smoothed HPVs in Pa; ``imu`` (n, 6) the raw accelerometer (m/s^2) and
    gyro (rad/s), NaN where the frame had none; ``frames`` the frames the bag held.
    """

    values: np.ndarray
    recording: np.ndarray
    sample: np.ndarray
    hpv: np.ndarray
    imu: np.ndarray
    frames: int

    @property
    def recordings(self):
        """Return the number of recordings the rows hold."""
        return len(np.unique(self.recording))


def bag_rows(bag_path, pretreatment=PretreatmentSettings(), warmup_s=4.0, namespace=None,
             input_topics=DEFAULTS.input_topics):
    """
    Return the :class:`BagRows` of a bag with ground truth.

    ``pretreatment`` forms the HPVs (its ``rate_hz`` must be the bag's frame rate or a
    whole fraction of it, to which the frames are averaged);
    ``warmup_s`` (s) is dropped after each start, change or gap (module docstring);
    ``namespace`` and ``input_topics`` choose the bag's topics as ``evaluate --bag``
    does; recordings are numbered from 0. A bag without ground truth or ``flow_on``, at
    another frame rate, whose tare frames had the flow on, or that gives no row at all
    raises ``ValueError`` saying why.
    """
    if not warmup_s >= 0:
        raise ValueError(f'warmup_s must be >= 0, got {warmup_s}')
    decimator = FrameDecimator(pretreatment.rate_hz, DEFAULTS.max_gap_s)
    with BagReader(bag_path, namespace) as bag:
        frames = BagFrames(bag, replace(DEFAULTS, input_topics=input_topics))
        held = list(frames)
    read = [sample for sample in map(decimator.push, held) if sample is not None]
    if not frames.truth:
        raise ValueError(f'{bag_path}: no ground truth (ground_truth/relative_states): a '
                         'dataset needs the true states of every frame (docs/bags.md)')
    if not frames.flow_on:
        raise ValueError(f'{bag_path}: no ground_truth/flow_on: a dataset needs to know when '
                         'the flow runs, to tare in still water and keep the flow-on frames')
    tare = pretreatment.tare_samples
    if len(read) <= tare:
        raise ValueError(f"{bag_path}: {len(read)} samples, not more than the tare's {tare}")
    stamps = np.array([frame.stamp_ns for frame in read], dtype=np.int64)
    periods = np.diff(stamps) * 1e-9 * pretreatment.rate_hz
    if abs(np.median(periods) - 1.0) > RATE_TOLERANCE:
        raise ValueError(f'{bag_path}: frames come at '
                         f'{pretreatment.rate_hz / np.median(periods):.1f} Hz, the '
                         f'pretreatment is at {pretreatment.rate_hz:g} Hz')
    truth, flow = frames.truth_at(stamps)
    if flow[:tare].any():
        raise ValueError(f'{bag_path}: the flow is on during the first {tare} samples, which '
                         'the tare averages: record a still-water lead-in first')
    accel = np.array([frame.accel_mps2 for frame in read], dtype=float)
    imu = np.hstack([accel, np.array([frame.gyro_radps for frame in read], dtype=float)])
    hpv = pretreat_recording(np.array([frame.pressure_pa for frame in read]), accel,
                             pretreatment)
    # A stretch starts at the first frame, after lost frames, where the flow comes on,
    # and where the truth changes (or goes missing).
    lost = (periods < _ONE_PERIOD[0]) | (periods > _ONE_PERIOD[1])
    changed = ~np.all((truth[1:] == truth[:-1]) & np.isfinite(truth[1:]), axis=1)
    starts = np.concatenate([[True], lost | changed | (flow[1:] & ~flow[:-1])])
    stretch = np.cumsum(starts) - 1
    since = np.arange(len(read)) - np.flatnonzero(starts)[stretch]
    warmup = round(warmup_s * pretreatment.rate_hz)
    kept = flow & np.all(np.isfinite(truth), axis=1) & (since >= warmup) \
        & (np.arange(len(read)) >= tare)
    if not kept.any():
        raise ValueError(_why_no_row(bag_path, flow, changed, since, warmup_s,
                                     pretreatment.rate_hz))
    # Recordings numbered in order among the stretches that keep rows.
    numbers = np.unique(stretch[kept], return_inverse=True)[1]
    return BagRows(values=truth[kept], recording=numbers,
                   sample=since[kept] - warmup, hpv=hpv[kept], imu=imu[kept],
                   frames=len(held))


def _why_no_row(bag_path, flow, changed, since, warmup_s, rate_hz):
    """Return the error of a bag that gives no row: what kept every frame out."""
    if not flow.any():
        return f'{bag_path}: no row: the flow is never on (ground_truth/flow_on)'
    longest_s = (since[flow].max() + 1) / rate_hz
    changes, flowing = int(np.count_nonzero(changed & flow[1:])), int(np.count_nonzero(flow))
    text = (f'{bag_path}: no row: the longest stretch with the flow on, the true states '
            f'held and no frame lost lasts {longest_s:.2f} s, not more than the warm-up '
            f'({warmup_s:g} s, --warmup-s); the true states changed at {changes} of '
            f'{flowing} flow-on frames')
    if changes > 0.1 * flowing:
        text += (": a measured (noisy) truth must be given as the rig's set points, "
                 'held for each recording')
    return text


def join_rows(parts):
    """Return the :class:`BagRows` of several bags in one, recordings numbered across them."""
    offsets = np.cumsum([0] + [rows.recordings for rows in parts])
    return BagRows(
        values=np.concatenate([rows.values for rows in parts]),
        recording=np.concatenate([rows.recording + offset
                                  for rows, offset in zip(parts, offsets)]),
        sample=np.concatenate([rows.sample for rows in parts]),
        hpv=np.concatenate([rows.hpv for rows in parts]),
        imu=np.concatenate([rows.imu for rows in parts]),
        frames=sum(rows.frames for rows in parts))


def swept_state(rows, source):
    """
    Return the one state that a one-at-a-time session (study protocol) sweeps.

    ``rows`` are the session's :class:`BagRows`. Every other state must sit at its
    nominal value (``layout.off_nominal``: within 0.1 % of its grid's span)
    on every row; rows at the nominal values belong to the swept state's experiment, as
    the grid holds its nominal value. A session that moves several states, or none,
    raises ``ValueError`` naming ``source`` and the states.
    """
    moved = [state for column, state in enumerate(STATES)
             if off_nominal(state, rows.values[:, column]).any()]
    if len(moved) == 1:
        return moved[0]
    if not moved:
        raise ValueError(f'{source}: every row has the nominal states, so it sweeps none: '
                         'record the whole sweep of a state in one bag')
    raise ValueError(f'{source}: the states {", ".join(moved)} leave their nominal values, '
                     'so it is no one-at-a-time session: write it with --protocol joint')
