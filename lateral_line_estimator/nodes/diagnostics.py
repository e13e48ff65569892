"""
Build diagnostic_msgs messages from plain dicts (diagnostic_updater is not available).

A status is a dict ``{'name', 'level', 'message', 'hardware_id', 'values'}``; ``level``
is one of :data:`LEVELS` (or the message's byte constant), ``values`` a dict whose
values are turned into strings (floats with 6 significant digits).
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

#: Where diagnostics go: the absolute topic diagnostic_aggregator and rqt_robot_monitor
#: read, whatever the node's namespace; status names carry the node's full name.
DIAGNOSTICS_TOPIC = '/diagnostics'

LEVELS = {
    'OK': DiagnosticStatus.OK,
    'WARN': DiagnosticStatus.WARN,
    'ERROR': DiagnosticStatus.ERROR,
    'STALE': DiagnosticStatus.STALE,
}


def _text(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def diagnostic_status(name, level='OK', message='', hardware_id='', values=None):
    """Return a DiagnosticStatus; ``level`` a name of :data:`LEVELS` or its byte value."""
    return DiagnosticStatus(
        name=name, level=LEVELS[level] if isinstance(level, str) else bytes([level]),
        message=message, hardware_id=hardware_id,
        values=[KeyValue(key=str(key), value=_text(value))
                for key, value in (values or {}).items()])


def diagnostic_array(stamp, statuses):
    """Return a DiagnosticArray with header stamp ``stamp`` (a Time message) and the statuses."""
    array = DiagnosticArray(status=[diagnostic_status(**status) for status in statuses])
    array.header.stamp = stamp
    return array


def values_of(status):
    """Return a DiagnosticStatus's values as a {key: value string} dict (for consumers)."""
    return {pair.key: pair.value for pair in status.values}
