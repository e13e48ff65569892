"""Helpers for tests that start a program and stop it with a signal."""

import signal


def default_sigint():
    """
    Give the child SIGINT's default action (``preexec_fn``).

    A test run started as a background job has SIGINT ignored, and a child inheriting
    that would never see the SIGINT the test sends.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
