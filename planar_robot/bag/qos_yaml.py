"""Offered QoS profiles as rosbag2 stores them (metadata.yaml version 9 and MCAP channel metadata).

A ``QosDict`` has lower-case policy names and ``{sec, nsec}`` durations. Parsing is rosbags'.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import yaml

from planar_robot._typing import sec_nanosec

if TYPE_CHECKING:  # rosbags' reader is imported where a profile is parsed
    from rosbags.rosbag2.metadata import QosDict, QosTimeDict


def duration(ns: int) -> QosTimeDict:
    """A duration in integer nanoseconds as rosbag2's ``{sec, nsec}``."""
    sec, nsec = sec_nanosec(ns)
    return {'sec': sec, 'nsec': nsec}


def profile(*, history: str, depth: int, reliability: str, durability: str, deadline_ns: int,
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
    """The YAML text of ``profiles`` (``offered_qos_profiles``); ``[]`` for none, as rosbag2."""
    if not profiles:
        return '[]'
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def parse(value: str | list[QosDict] | None) -> list[QosDict]:
    """Version 9 profiles of channel metadata text or a metadata.yaml list; ``ValueError``."""
    if not value:
        return []
    # Here, not at the top: recorders and nodes never parse, and rosbags' reader is slow to load
    from rosbags.rosbag2 import ReaderError
    from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

    try:
        items = yaml.safe_load(value) if isinstance(value, str) else value
        if not isinstance(items, list):
            raise ValueError(f'offered_qos_profiles is not a list: {value!r}')
        return dump_qos_v9(parse_qos(items))
    except yaml.YAMLError as exc:
        raise ValueError(f'offered_qos_profiles is not YAML: {exc}') from None
    except ReaderError as exc:
        raise ValueError(str(exc)) from None
    except (KeyError, TypeError, AttributeError) as exc:  # parse_qos on an incomplete profile
        raise ValueError(f'offered_qos_profiles has an incomplete profile '
                         f'({type(exc).__name__}: {exc}): {value!r}') from None


def all_have(profiles: list[QosDict], key: str, value: str) -> bool:
    """True iff there is at least one profile and every one has ``key == value``."""
    return bool(profiles) and all(p.get(key) == value for p in profiles)


def is_latched(profiles: list[QosDict]) -> bool:
    """True iff every offering publisher was transient-local (a static/latched topic)."""
    return all_have(profiles, 'durability', 'transient_local')


def is_reliable(profiles: list[QosDict]) -> bool:
    """True iff every offering publisher was reliable (an empty list counts as reliable)."""
    return not profiles or all_have(profiles, 'reliability', 'reliable')
