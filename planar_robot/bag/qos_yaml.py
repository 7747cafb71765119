"""Offered QoS profiles as rosbag2 stores them (metadata.yaml version 9 and MCAP channel metadata).

A profile is a plain dict with rosbag2's keys (``history``, ``depth``, ``reliability``,
``durability``, ``deadline``, ``lifespan``, ``liveliness``, ``liveliness_lease_duration``,
``avoid_ros_namespace_conventions``); policies are lower-case names (version 9), durations
``{sec, nsec}``. No rclpy here.
"""

from __future__ import annotations

from typing import Any

import yaml

from planar_robot._typing import SECOND_NS

QosDict = dict[str, Any]


# rosbag2 < 9 stored policies as rmw enum integers; map them to the version 9 names.
_V8_NAMES = {
    'history': ['system_default', 'keep_last', 'keep_all', 'unknown'],
    'reliability': ['system_default', 'reliable', 'best_effort', 'unknown', 'best_available'],
    'durability': ['system_default', 'transient_local', 'volatile', 'unknown', 'best_available'],
    'liveliness': ['system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
                   'best_available'],
}


def duration(ns: int) -> dict[str, int]:
    """A duration in integer nanoseconds as rosbag2's ``{sec, nsec}``."""
    sec, nsec = divmod(int(ns), SECOND_NS)
    return {'sec': sec, 'nsec': nsec}


def profile(history: str, depth: int, reliability: str, durability: str, deadline_ns: int,
            lifespan_ns: int, liveliness: str, lease_ns: int,
            avoid_ros_namespace_conventions: bool = False) -> QosDict:
    """One offered profile in rosbag2's version 9 layout (policies as lower-case names)."""
    return {
        'history': history.lower(),
        'depth': int(depth),
        'reliability': reliability.lower(),
        'durability': durability.lower(),
        'deadline': duration(deadline_ns),
        'lifespan': duration(lifespan_ns),
        'liveliness': liveliness.lower(),
        'liveliness_lease_duration': duration(lease_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def dump(profiles: list[QosDict]) -> str:
    """The YAML text of ``profiles`` (the ``offered_qos_profiles`` channel metadata value)."""
    if not profiles:
        return ''
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip()


def _normalize(item: QosDict) -> QosDict:
    out = dict(item)
    for key, names in _V8_NAMES.items():
        value = out.get(key)
        if isinstance(value, int) and not isinstance(value, bool):
            out[key] = names[value] if 0 <= value < len(names) else 'unknown'
        elif isinstance(value, str):
            out[key] = value.lower()
    return out


def parse(value: str | list[QosDict] | None) -> list[QosDict]:
    """Profiles from channel metadata text or a metadata.yaml list (versions 8 and 9)."""
    if not value:
        return []
    items = yaml.safe_load(value) if isinstance(value, str) else value
    if not isinstance(items, list):
        raise ValueError(f'offered_qos_profiles is not a list: {value!r}')
    return [_normalize(item) for item in items if isinstance(item, dict)]


def all_have(profiles: list[QosDict], key: str, value: str) -> bool:
    """True iff there is at least one profile and every one has ``key == value``."""
    return bool(profiles) and all(p.get(key) == value for p in profiles)


def is_latched(profiles: list[QosDict]) -> bool:
    """True iff every offering publisher was transient-local (a static/latched topic)."""
    return all_have(profiles, 'durability', 'transient_local')


def is_reliable(profiles: list[QosDict]) -> bool:
    """True iff every offering publisher was reliable (an empty list counts as reliable)."""
    return not profiles or all_have(profiles, 'reliability', 'reliable')
