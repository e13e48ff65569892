"""
The virtual board's streaming loop: frames paced in real time onto a pseudo-terminal.

It runs :class:`~lateral_line_estimator.sim.FlumeSimulator` for a relative state
(SI units) or a schedule file (``board.BoardSettings``), starting with a lead-in of
still water (flow and fin stopped, the way a flume session starts), and writes the
encoded frames to a pseudo-terminal whose slave path is the first line of standard
output (and, with ``link``, a symlink kept pointing at it). With ``output`` and ``duration_s``
it writes a raw capture as fast as it can instead. ``commands.virtual_stm32`` is its
command line.

Faults for testing the driver: flipped bytes, dropped frames, garbage bursts, an
unplugged cable (the pseudo-terminal closed and re-created), a stuck sensor and a
sensor flagged invalid. :func:`run` returns a summary of what was sent and injected,
with the sequence numbers of the faulted frames; ``send_log`` logs every frame sent
whole with the wall time of its write (for latency measurements).

Like a UART with nothing on the other end, the board sends into the void while no
program holds the pseudo-terminal open: such frames are counted, not queued, so a
driver never receives stale frames.
"""

import gc
import time

from lateral_line_estimator.driver.protocol import encode
from lateral_line_estimator.sim.board import FaultInjector, FrameSource
from lateral_line_estimator.sim.pseudo_terminal import PseudoTerminal


class RealTimeClock:
    """
    Pace frames at their board time, counted from the first frame.

    The board's clock (``mcu_time_us``) never pauses, like a real MCU's: if the host
    falls behind, the late frames go out at once, as a stalled USB link delivers them.
    """

    def __init__(self):
        self._start = None

    def wait_until(self, time_s):
        """Sleep until board time ``time_s`` (s) is due."""
        now = time.monotonic()
        if self._start is None:
            self._start = now - time_s
        delay = self._start + time_s - now
        if delay > 0:
            time.sleep(delay)


def run(settings, stop):
    """Generate, fault and send frames until ``duration_s`` or ``stop()``; return the stats."""
    source = FrameSource(settings)
    faults = FaultInjector(settings)
    stats = faults.stats
    sent_log = open(settings.sent_log, 'wb') if settings.sent_log else None
    send_log = open(settings.send_log, 'w', encoding='ascii') if settings.send_log else None
    capture = open(settings.output, 'wb') if settings.output else None
    terminal = None
    if capture is None:
        terminal = PseudoTerminal(settings.link)
        terminal.create()
    clock = RealTimeClock()
    count = 0
    # Set-up objects (simulator, scipy) never become garbage: keep full collections,
    # which would delay frames, from walking them.
    gc.freeze()
    try:
        while not stop():
            for frame in source.frames():
                time_s = count / settings.rate_hz
                if settings.duration_s is not None and time_s >= settings.duration_s or stop():
                    return stats
                count += 1
                data = encode(frame, settings.frame_format)
                if sent_log is not None:
                    sent_log.write(data)
                wire, carries_frame = faults.apply(frame, data)
                if capture is None:
                    clock.wait_until(time_s)
                if settings.unplugged(time_s):
                    if terminal is not None and terminal.master is not None:
                        terminal.close()
                        stats['unplugs'] += 1
                    stats['frames_unplugged'] += 1
                    continue
                if terminal is not None:
                    if terminal.master is None:
                        terminal.create()
                    if not terminal.listened():
                        stats['frames_unheard'] += 1
                        continue
                # Taken before the write: a board descheduled right after it would
                # otherwise log a send time later than the frame's arrival.
                sent_ns = time.time_ns()
                if capture is not None:
                    capture.write(wire)
                elif terminal.write(wire) < len(wire):
                    stats['frames_truncated'] += 1
                    continue
                if carries_frame:
                    faults.sent(frame)
                    if send_log is not None:
                        send_log.write(f'{frame.seq} {sent_ns}\n')
    finally:
        for handle in (sent_log, send_log, capture):
            if handle is not None:
                handle.close()
        if terminal is not None:
            terminal.drain()
            terminal.close()
    return stats
