"""Message types by name: classes, definitions, hashes and CDR decoding (rosbags' Jazzy typestore).

No rclpy here. Type names are ROS 2 full names, ``pkg/msg/Type``.
"""

from __future__ import annotations

from functools import cache, lru_cache
import importlib
import os
from pathlib import Path
import re
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

TF_TYPE = 'tf2_msgs/msg/TFMessage'

SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'


class UnknownTypeError(LookupError):
    """A message type neither rosbags' Jazzy typestore nor any ``share/<pkg>/msg`` defines."""


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The process-wide Jazzy typestore (extended on demand with installed ``.msg`` files)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _share_file(pkg: str, kind: str, filename: str) -> Path | None:
    """The first ``share/<pkg>/<kind>/<filename>`` on ``AMENT_PREFIX_PATH``, or None."""
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        path = Path(prefix) / 'share' / pkg / kind / filename
        if path.is_file():
            return path
    return None


_SRV_SEPARATOR = re.compile(r'^---[ \t]*$\n?', re.MULTILINE)
SERVICE_PARTS = ('_Request', '_Response')
"""Suffixes of a service's two message types (``std_srvs/srv/Empty_Request``)."""


def _msg_text(msgtype: str) -> str | None:
    """The ``.msg`` text of ``msgtype``; a service's part is its ``.srv`` file's half."""
    pkg, kind, name = msgtype.split('/')
    path = _share_file(pkg, kind, f'{name}.msg')
    if path is not None:
        return path.read_text()
    part = next((s for s in SERVICE_PARTS if name.endswith(s)), None)
    srv = None if kind != 'srv' or part is None else _share_file(
        pkg, 'srv', f'{name.removesuffix(part)}.srv')
    if srv is None:
        return None
    request, response = _SRV_SEPARATOR.split(srv.read_text(), maxsplit=1)
    return request if part == '_Request' else response


EMPTY_MEMBER = 'uint8 structure_needs_at_least_one_member\n'
"""What rosidl puts in a message with no field (its CDR holds that one byte)."""


def _parse_msg(text: str, msgtype: str) -> dict[str, Any]:
    """Rosbags field definitions of ``.msg`` ``text`` named ``msgtype`` (or a service's part).

    A service's part is parsed as ``pkg/msg/Type_Request``, so that its relative field types
    name ``pkg/msg/...`` as rosidl resolves them.
    """
    pkg, kind, name = msgtype.split('/')
    parsed = get_types_from_msg(text, f'{pkg}/msg/{name}')
    consts, fields = parsed.pop(f'{pkg}/msg/{name}', ([], []))
    parsed[msgtype] = (consts, fields) if fields else get_types_from_msg(
        EMPTY_MEMBER, msgtype.replace('/srv/', '/msg/')).popitem()[1]
    return parsed


def _referenced_types(fielddef: Any) -> list[str]:
    """Complex type names referenced by one parsed field definition (nested in arrays)."""
    names: list[str] = []
    stack = [fielddef]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            if '/' in item:
                names.append(item)
        elif isinstance(item, tuple | list):
            stack.extend(item)
    return names


def ensure_type(msgtype: str) -> None:
    """Make ``msgtype`` and its dependencies known (from installed files); ``UnknownTypeError``."""
    store = typestore()
    if msgtype in store.fielddefs:
        return
    if msgtype.count('/') != 2:
        raise UnknownTypeError(f'{msgtype!r} is not a full type name like pkg/msg/Type')
    found: dict[str, Any] = {}
    pending = [msgtype]
    while pending:
        name = pending.pop()
        if name in store.fielddefs or name in found:
            continue
        text = _msg_text(name) if name.count('/') == 2 else None
        if text is None:
            raise UnknownTypeError(f'no definition of {name!r} (needed by {msgtype!r})')
        types = _parse_msg(text, name)
        found.update(types)
        for _consts, fields in types.values():
            for _fname, fdef in fields:
                pending.extend(_referenced_types(fdef))
    store.register(found)


@cache
def message_definition(msgtype: str) -> str:
    """The ``ros2msg`` text of ``msgtype`` with its dependencies, as rosbag2 stores it."""
    ensure_type(msgtype)
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text


@cache
def type_hash(msgtype: str) -> str:
    """The ``RIHS01_...`` type description hash of ``msgtype``."""
    ensure_type(msgtype)
    return typestore().hash_rihs01(msgtype)


def import_message_class(msgtype: str) -> type | None:
    """The Python message class of ``pkg/msg/Type`` (``from pkg.msg import Type``), or None."""
    try:
        pkg, kind, name = msgtype.split('/')
        cls = getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        return None
    return cls if isinstance(cls, type) else None


def decode(cdr: bytes | memoryview, msgtype: str) -> Any:
    """Deserialize CDR bytes of ``msgtype`` into a rosbags message object (for checks, viewers)."""
    ensure_type(msgtype)
    return typestore().deserialize_cdr(cdr, msgtype)
