"""
The estimator's core, ROS-free: what runs on the robot for every frame.

Frames assembled by stamp (``frame_sync``) -> tare, attitude correction and smoothing
(``pretreatment``) -> per-state features (``features``) -> packed forests (``forest``,
evaluated by ``forest_eval``) from a model bundle (``bundle``) -> estimates
(``estimator``), configured by ``settings``.
"""

from lateral_line_estimator.estimation.bundle import BundleError, load_bundle, ModelBundle
from lateral_line_estimator.estimation.estimator import (Estimate, EstimateFlag, EstimateSet,
                                                         OnlineEstimator)
from lateral_line_estimator.estimation.frame_sync import FrameSynchronizer, SensorFrame
from lateral_line_estimator.estimation.settings import ESTIMATOR_PARAMETERS, EstimatorSettings

__all__ = ['BundleError', 'Estimate', 'EstimateFlag', 'EstimateSet', 'ESTIMATOR_PARAMETERS',
           'EstimatorSettings', 'FrameSynchronizer', 'load_bundle', 'ModelBundle',
           'OnlineEstimator', 'SensorFrame']
