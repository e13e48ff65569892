"""
The board driver's core, ROS-free: STM32 bytes -> frames -> checked readings.

``protocol`` parses and encodes the frames, ``readings`` turns one frame into SI
readings with validity, ``timestamps`` stamps them, ``serial_link`` runs the port.
"""

from lateral_line_estimator.driver.protocol import (encode, Frame, FRAME_FORMATS, make_parser,
                                                    ParserCounters)
from lateral_line_estimator.driver.readings import Readings, readings_from_frame
from lateral_line_estimator.driver.serial_link import LinkSettings, SerialLink
from lateral_line_estimator.driver.timestamps import ReceiveStamps, StampSmoother

__all__ = ['encode', 'Frame', 'FRAME_FORMATS', 'LinkSettings', 'make_parser',
           'ParserCounters', 'ReceiveStamps', 'Readings', 'readings_from_frame', 'SerialLink',
           'StampSmoother']
