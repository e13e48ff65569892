"""
Detach a node's DDS participant from discovery before the node is destroyed.

Destroying a context's last node deletes its Fast DDS participant, and rmw_fastrtps
first calls ``DomainParticipant::set_listener(nullptr)``, which waits with no time
limit for discovery callbacks in progress to end. In Fast DDS 2.14 (the Jazzy wheels')
that unlimited wait computes its deadline as ``time_point::max()`` moved to the system
clock, which overflows into the past: the timed wait returns at once, and the thread
spins holding the participant's listener mutex. A discovery callback that was running
(a peer adding or removing a topic at that moment, typically a peer that stops at the
same time) needs that mutex to finish, never gets it, and the spin goes on for good:
the node's main thread stays in native code with the GIL held and no signal handler of
Python runs again (docs/estimator.md, "Stopping", has the stacks).

:func:`detach_discovery` makes the same call first with a finite timeout, whose wait
releases the mutex: the running callback ends, no further one starts, and rmw's own
call then finds nothing to wait for. It goes through the native libraries with ctypes
(rclpy has no binding for it), finds them by the names they are already loaded under,
and does nothing under another RMW implementation.
"""

import ctypes
import os

from rclpy.utilities import get_rmw_implementation_identifier

#: Seconds to wait for discovery callbacks in progress (they take microseconds).
DETACH_TIMEOUT_S = 1
_FASTRTPS = 'rmw_fastrtps_cpp'
_GET_PARTICIPANT = '_ZN16rmw_fastrtps_cpp22get_domain_participantEP10rmw_node_s'
#: DomainParticipant::set_listener(DomainParticipantListener*, std::chrono::seconds)
_SET_LISTENER = ('_ZN8eprosima7fastdds3dds17DomainParticipant12set_listenerEPNS1_25Domain'
                 'ParticipantListenerENSt6chrono8durationIlSt5ratioILl1ELl1EEEE')
_RETCODE_OK = 0


def _loaded(name):
    """Return the already loaded library ``name`` (never loads a second copy)."""
    return ctypes.CDLL(name, mode=os.RTLD_NOLOAD)


def _functions():
    """Return the three native functions, with their signatures."""
    get_rmw_handle = _loaded('librcl.so').rcl_node_get_rmw_handle
    get_rmw_handle.restype, get_rmw_handle.argtypes = ctypes.c_void_p, [ctypes.c_void_p]
    get_participant = getattr(_loaded('librmw_fastrtps_cpp.so'), _GET_PARTICIPANT)
    get_participant.restype, get_participant.argtypes = ctypes.c_void_p, [ctypes.c_void_p]
    set_listener = getattr(_loaded('libfastrtps.so.2.14'), _SET_LISTENER)
    set_listener.restype = ctypes.c_int32
    set_listener.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64]
    return get_rmw_handle, get_participant, set_listener


def detach_discovery(node, timeout_s=DETACH_TIMEOUT_S):
    """
    Stop ``node``'s participant from calling discovery callbacks; return what happened.

    Call it right before destroying the context's last node, when nothing reads the
    ROS graph any more. Returns 'detached', 'timed out' (a callback ran longer than
    ``timeout_s`` s: the destroy may then hang) or 'not Fast DDS 2.14' (another RMW
    implementation or library version: nothing done).
    """
    if get_rmw_implementation_identifier() != _FASTRTPS:
        return 'not Fast DDS 2.14'
    try:
        get_rmw_handle, get_participant, set_listener = _functions()
    except (OSError, AttributeError):
        return 'not Fast DDS 2.14'
    with node.handle:
        participant = get_participant(get_rmw_handle(node.handle.pointer))
        if not participant:
            return 'not Fast DDS 2.14'
        code = set_listener(participant, None, int(timeout_s))
    return 'detached' if code == _RETCODE_OK else 'timed out'
