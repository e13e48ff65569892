"""Subcommands of ``lateral-line``, one module each (see ``lateral_line_estimator.cli``)."""
