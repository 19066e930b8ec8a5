"""Helpers shared by the console's nodes: message classes by name, QoS from the graph."""

from __future__ import annotations

import importlib
from typing import Any

from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from amphib_console.errors import ConsoleError
from amphib_console.topics import STAMP_FIRST_FIELD_TYPES


def message_class(type_name: str) -> Any:
    """The Python message class of ``'pkg/msg/Type'`` (ConsoleError if not installed)."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ConsoleError(f'{type_name!r} is not a message type name (pkg/msg/Type)')
    pkg, sub, name = parts
    try:
        module = importlib.import_module(f'{pkg}.{sub}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise ConsoleError(f'message type {type_name} is not installed') from None


def starts_with_stamp(msg_class: Any) -> bool:
    """True when the class's first field is a Header or a Time (its stamp leads the CDR)."""
    fields = msg_class.get_fields_and_field_types()
    if not fields:
        return False
    first = next(iter(fields.values()))
    return first in STAMP_FIRST_FIELD_TYPES


def subscription_qos(node: Node, topic: str, depth: int) -> tuple[QoSProfile, str]:
    """QoS that matches every current publisher of ``topic``, and its bag name.

    Reliable only if all publishers are reliable (a reliable reader does not match a
    best-effort writer); transient-local only if all publishers offer it.

    Returns
    -------
    (QoSProfile, str)
        The subscription profile (KEEP_LAST ``depth``) and ``'reliable'``,
        ``'best_effort'`` or ``'reliable_transient_local'`` for the bag's
        ``offered_qos_profiles``.
    """
    infos = node.get_publishers_info_by_topic(topic)
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    transient = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if reliable and transient
                    else DurabilityPolicy.VOLATILE))
    if not reliable:
        name = 'best_effort'
    elif transient:
        name = 'reliable_transient_local'
    else:
        name = 'reliable'
    return qos, name


def publisher_qos(name: str, depth: int) -> QoSProfile:
    """Publisher profile for a bag QoS name (see :func:`subscription_qos`)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT if name == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if name == 'reliable_transient_local'
                    else DurabilityPolicy.VOLATILE))
