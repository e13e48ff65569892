"""
The board's end of a pseudo-terminal: a serial port the driver opens by its path.

Like a UART with nothing on the other end, writes while no program holds the slave open
are lost, not queued; closing the master is a pulled cable.
"""

import fcntl
import os
import select
import struct
import termios
import time
import tty


class PseudoTerminal:
    """The board's end of a pseudo-terminal; the driver opens the slave path."""

    def __init__(self, link=None):
        self._link = link
        self.master = None
        self.path = None

    def create(self):
        """Create a new pseudo-terminal (raw mode) and point the link at it."""
        self.master, slave = os.openpty()
        # Raw mode on the slave, so bytes reach the reader untranslated.
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(self.master, False)
        self._poll = select.poll()
        self._poll.register(self.master, select.POLLOUT)
        if self._link is not None:
            temporary = self._link.with_name(self._link.name + '.tmp')
            temporary.unlink(missing_ok=True)
            temporary.symlink_to(self.path)
            temporary.replace(self._link)
        print(self.path, flush=True)

    def drain(self, timeout_s=1.0):
        """
        Wait until a listening reader has read every byte written (at most ``timeout_s``).

        Closing the master discards what the reader has not read yet; a real board's last
        frames are on the wire when it stops, so a session's end waits for them.
        """
        if self.master is None or not self.listened():
            return
        try:
            reader_side = os.open(self.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return
        try:
            deadline = time.monotonic() + timeout_s
            # The kernel moves written bytes to the reader's queue asynchronously: look
            # only after a moment, and for an empty queue twice in a row.
            empty_polls = 0
            while empty_polls < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
                pending = fcntl.ioctl(reader_side, termios.FIONREAD, b'\0' * 4)
                empty_polls = empty_polls + 1 if struct.unpack('i', pending)[0] == 0 else 0
        finally:
            os.close(reader_side)

    def close(self):
        """Close the pseudo-terminal: the reader sees the device vanish."""
        if self._link is not None:
            self._link.unlink(missing_ok=True)
        if self.master is not None:
            os.close(self.master)
            self.master = None

    def listened(self):
        """Return True if a program holds the slave open (no hang-up on the master)."""
        return not any(event & select.POLLHUP for _, event in self._poll.poll(0))

    def write(self, data):
        """Write all of ``data`` or as much as fits; return the bytes written."""
        try:
            return os.write(self.master, data)
        except OSError:
            # Full (EAGAIN) or the reader just hung up (EIO): the bytes are lost, as on a
            # UART; the board carries on.
            return 0
