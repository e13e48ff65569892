"""
The flume simulator: the leader's wake on the follower's skin, and its sensors.

``FlumeSimulator`` streams ``Recording`` blocks; ``SimConfig`` holds every constant
(docs/simulator.md explains the model, its constants and its limits).
"""

from lateral_line_estimator.sim.config import MS5803_OSR, OsrSpec, SimConfig
from lateral_line_estimator.sim.flume import FlumeSimulator, Recording

__all__ = ['FlumeSimulator', 'MS5803_OSR', 'OsrSpec', 'Recording', 'SimConfig']
