"""
The stream's sample rate, measured from its stamps, against the bundle's.

The pretreatment and the features count samples: a window of 4 s is 200 samples at the
bundle's 50 Hz. A board that sends frames at another rate (firmware set to 60 Hz, a
simulator started with ``--rate-hz 60``) would squeeze or stretch every window in
time, and the forests would answer with confident, wrong values: at 100 Hz, before such
a stream was averaged to 50 Hz (``estimation/decimation.py``), the demo's f read 0.68 Hz
for 0.80, all of it published as valid. So the estimator measures the rate of the
samples its windows get from the stamps and flags every state ``WRONG_RATE`` while it
differs from the bundle's by more than :data:`RATE_TOLERANCE`.

The samples counted are the frames plus those filled in for lost frames (a gap of n
periods brings n samples), so lost frames do not make a 50 Hz stream look slow; a slow
stream whose gaps fill whole periods is flagged ``LOST_FRAMES`` instead.
"""

from collections import deque
import math

#: Largest relative difference between the measured and the bundle's rate: 5 % moves
#: a 0.8 Hz tail beat by 0.04 Hz, several times the study's frequency error.
RATE_TOLERANCE = 0.05
#: Frames the rate is measured over (2 s at 50 Hz) ...
RATE_WINDOW_FRAMES = 100
#: ... and the fewest that give a verdict: a stream's first half second is not judged.
RATE_MIN_SAMPLES = 25


class SampleRateCheck:
    """
    The sample rate (Hz) of a stream of stamps, and whether it is the expected one.

    ``rate_hz`` is the rate the bundle was trained at; ``tolerance`` the largest
    relative difference accepted; the rate is measured over the last ``window_frames``
    frames once they hold ``min_samples``. :meth:`push` takes each frame's stamp (ns) and the
    samples it brought (1, plus those filled in before it); :meth:`reset` starts over
    (a gap, a new stream).
    """

    def __init__(self, rate_hz, tolerance=RATE_TOLERANCE, window_frames=RATE_WINDOW_FRAMES,
                 min_samples=RATE_MIN_SAMPLES):
        if not rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, got {rate_hz}')
        self.rate_hz = float(rate_hz)
        self.tolerance = float(tolerance)
        self.min_samples = int(min_samples)
        # (stamp ns, samples up to and including that frame) per frame.
        self._history = deque(maxlen=int(window_frames))
        self._samples = 0
        self.wrong = False

    def reset(self):
        """Forget the stamps seen: the next frames start a new measurement."""
        self._history.clear()
        self._samples = 0
        self.wrong = False

    def push(self, stamp_ns, samples=1):
        """Add a frame stamped ``stamp_ns`` (ns) that brought ``samples`` samples."""
        self._samples += samples
        self._history.append((stamp_ns, self._samples))
        measured = self.measured_hz
        self.wrong = math.isfinite(measured) and \
            abs(measured / self.rate_hz - 1.0) > self.tolerance

    @property
    def measured_hz(self):
        """Return the measured sample rate (Hz), or NaN before enough samples."""
        if len(self._history) < 2:
            return math.nan
        (first_ns, first), (last_ns, last) = self._history[0], self._history[-1]
        if last - first < self.min_samples or last_ns <= first_ns:
            return math.nan
        return (last - first) / ((last_ns - first_ns) * 1e-9)
