"""
Estimates with lost frames against a clean run of the same seed (issue 19, item 3).

    .venv/bin/python benchmarks/lost_frames.py [--models models] [--drop-rate 0.2]
        [--seconds 30] [--seed 0] [--json]

One simulated recording (nominal states: the tare's still water, then ``--seconds`` s
with flow) is given to the estimator twice: whole, and with each frame after the first
dropped with probability ``--drop-rate`` (its stamp simply missing, as a lost or
rejected frame is on the robot). Per state the figures are the median absolute error
against the simulator's truth over the valid estimates after the warm-up, in the state's
unit (d in mm, f in Hz, the angles A, phi, alpha, beta, gamma in deg), the median of
|lossy estimate - clean estimate| over the frames both runs estimated validly, and the
fraction of frames whose estimate is flagged ``LOST_FRAMES``. This measures accuracy,
not speed, so it runs anywhere.
"""

import argparse
import json
import math

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.estimator import OnlineEstimator
from lateral_line_estimator.layout import NOMINAL, STATES
from lateral_line_estimator.offline.estimator_bench import simulated_frames
from lateral_line_estimator.sim import FlumeSimulator
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np

#: How each state's error is shown: (unit label, factor from SI).
DISPLAY = {'d': ('mm', 1e3), 'f': ('Hz', 1.0),
           **{state: ('deg', 180 / math.pi) for state in ('A', 'phi', 'alpha', 'beta', 'gamma')}}


def run(bundle, frames, truth, warmup):
    """
    Return ({state: (median abs error in SI, fraction flagged LOST_FRAMES)}, values).

    ``values`` {state: {frame index: valid estimate}} after the warm-up.
    """
    estimator = OnlineEstimator(bundle)
    values = {state: {} for state in estimator.states}
    lost = dict.fromkeys(estimator.states, 0)
    for index, frame in frames:
        estimates = estimator.update(frame).estimates
        if index < warmup:
            continue
        for state, estimate in estimates.items():
            if estimate.valid:
                values[state][index] = estimate.value
            elif getattr(estimate.flags, 'name', '') == 'LOST_FRAMES':
                lost[state] += 1
    count = sum(1 for index, _ in frames if index >= warmup)
    figures = {}
    for state, valid in values.items():
        errors = [abs(value - truth[index, STATES.index(state)]) for index, value in valid.items()]
        figures[state] = (float(np.median(errors)) if errors else math.nan,
                          lost[state] / max(count, 1))
    return figures, values


def median_difference(clean, lossy):
    """Return the median |lossy - clean| over the frames both estimated validly, or NaN."""
    both = [abs(value - clean[index]) for index, value in lossy.items() if index in clean]
    return float(np.median(both)) if both else math.nan


def main(argv=None):
    """Print the clean and lossy figures per state."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--models', default='models')
    parser.add_argument('--drop-rate', type=float, default=0.2)
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    bundle = load_bundle(args.models)
    settings = bundle.pretreatment
    lead_in_s = settings.tare_samples / settings.rate_hz
    recording = FlumeSimulator(rate_hz=settings.rate_hz, seed=args.seed).run(
        Schedule.steady(NOMINAL, args.seconds, lead_in_s=lead_in_s))
    frames = list(enumerate(simulated_frames(recording, settings.rate_hz)))
    rng = np.random.default_rng(args.seed + 1)
    kept = [pair for pair in frames if pair[0] == 0 or rng.random() >= args.drop_rate]
    warmup = settings.tare_samples + max(model.warmup_samples(settings.rate_hz)
                                         for model in bundle.models.values()) + 1
    clean, clean_values = run(bundle, frames, recording.state, warmup)
    lossy, lossy_values = run(bundle, kept, recording.state, warmup)
    apart = {state: median_difference(clean_values[state], lossy_values[state])
             for state in clean}
    if args.json:
        print(json.dumps({'clean': clean, 'lossy': lossy, 'lossy_minus_clean': apart,
                          'drop_rate': args.drop_rate, 'seed': args.seed}))
        return 0
    print(f'{args.models}: {len(frames)} frames, {len(frames) - len(kept)} dropped '
          f'({args.drop_rate:.0%}), seed {args.seed}')
    print('state  unit  clean_median_error  lossy_median_error  median|lossy-clean|  '
          'lossy_flagged')
    for state in clean:
        unit, factor = DISPLAY[state]
        before, after = clean[state][0] * factor, lossy[state][0] * factor
        print(f'{state:<6} {unit:<5} {before:18.4f}  {after:18.4f}  '
              f'{apart[state] * factor:19.4f}  {lossy[state][1]:12.1%}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
