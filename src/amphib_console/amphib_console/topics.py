"""The recorded topic set (contract G) and small CDR helpers. Pure: no rclpy.

References
----------
OMG DDS-XTypes 1.3, sec. 7.6.3 (CDR encapsulation header: 2-byte representation id,
2 option bytes, then the payload aligned to its own start).
"""

from __future__ import annotations

import struct

#: Every topic of the ROS graph contract G, as relative names (resolved in the recorder's
#: namespace; ``/clock`` and ``/diagnostics`` are absolute, as ROS tools expect them).
DEFAULT_TOPICS: tuple[str, ...] = (
    '/clock', 'vehicle/odom', 'imu/data', 'vehicle/state', 'visual/pose', 'sound/cue',
    'cockpit/instruments', '/diagnostics', 'driver/input', 'motion/cue',
)

#: Message types whose serialized form starts with a ``builtin_interfaces/Time`` (directly,
#: or as the first field of a ``std_msgs/Header``): their stamp sits right after the
#: 4-byte encapsulation header.
STAMP_FIRST_FIELD_TYPES: frozenset[str] = frozenset({
    'std_msgs/Header', 'builtin_interfaces/Time',
})

_TIME = struct.Struct('<iI')
_TIME_BE = struct.Struct('>iI')


def leading_stamp_ns(data: bytes) -> int | None:
    """Time stamp at the start of a CDR message that begins with a ``Time``, ns.

    Parameters
    ----------
    data : bytes
        Serialized message (CDR with its 4-byte encapsulation header).

    Returns
    -------
    int or None
        ``sec * 1e9 + nanosec``; ``None`` if ``data`` is too short or the encapsulation is
        not plain CDR.
    """
    if len(data) < 12 or data[0] != 0:
        return None
    kind = data[1]  # 0 = CDR_BE, 1 = CDR_LE
    if kind == 1:
        sec, nsec = _TIME.unpack_from(data, 4)
    elif kind == 0:
        sec, nsec = _TIME_BE.unpack_from(data, 4)
    else:
        return None
    return sec * 1_000_000_000 + nsec


def parse_assignments(items: list[str] | tuple[str, ...]) -> dict[str, str]:
    """``['a=1', 'b.c=x']`` -> ``{'a': '1', 'b.c': 'x'}``; ValueError naming a bad item."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            raise ValueError(f'{item!r} is not NAME=VALUE')
        out[key.strip()] = value.strip()
    return out
