"""Topic names resolved as ROS 2 resolves plain names. Pure: no rclpy.

One rule for the three places that turn a topic name into the absolute name it stands for:
the sim's own bag writer (``sim --batch``), the console's recorder and replay, and rollid's
vehicle-run reader. A bag written by ``sim --batch`` or by the trial writer holds relative
names (``vehicle/odom``); ``ros2 bag record`` and ``amphib_console record`` hold absolute ones
(``/vehicle/odom``, ``/veh1/vehicle/odom``); both read the same way.

Only plain names: ``~`` (private) and ``{node}`` substitutions are not expanded (no Amphib
topic uses them).

References
----------
ROS 2 design, "Topic and Service name mapping to DDS" / "Names": a name that starts with
``/`` is absolute; any other name is relative to the node's namespace.
"""

from __future__ import annotations


def resolve_topic(name: str, namespace: str = '/') -> str:
    """Absolute name of topic ``name`` in ``namespace`` (``/`` = the root namespace).

    An absolute ``name`` is returned as it is; a relative one is put under ``namespace``.

    >>> resolve_topic('vehicle/odom', '/veh1')
    '/veh1/vehicle/odom'
    >>> resolve_topic('/clock', '/veh1')
    '/clock'
    >>> resolve_topic('imu/data')
    '/imu/data'
    """
    if name.startswith('/'):
        return name
    return f'{namespace.rstrip("/")}/{name}'
