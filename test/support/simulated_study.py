"""A small dataset directory written by the package's own ``lateral-line simulate``."""

from lateral_line_estimator.cli import main

#: Few recordings and samples: a whole analysis or training on them takes seconds.
SMALL_STUDY = ('--recordings', '2', '--samples', '20')


def simulate_small_study(directory, states=('f', 'beta')):
    """Write ``<state>.csv`` of each of ``states`` and pretreatment.json; return the dir."""
    for state in states:
        assert main(['simulate', '--experiment', state, '--out', str(directory),
                     *SMALL_STUDY]) == 0
    return directory
