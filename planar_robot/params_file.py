"""ROS 2 parameter files read as plain YAML (PyYAML, no ROS): one node's ``ros__parameters``.

Sections ``/**`` (every node) and ``node`` or ``/node`` are merged in ROS's order, the node's
own winning; namespaced layouts (``/ns: node: ros__parameters:``) are not read.
"""

from __future__ import annotations

from collections.abc import Mapping
import os
from pathlib import Path
from typing import Any

import yaml

__all__ = ['ParamsFileError', 'node_params', 'read', 'sections']

WILDCARD = '/**'


class ParamsFileError(ValueError):
    """A parameters file that cannot be read or has the wrong shape; the message names it."""


def read(path: str | os.PathLike[str], what: str = 'parameters') -> dict[str, Any]:
    """The YAML mapping of ``path`` (empty: ``{}``); ``ParamsFileError`` if not one."""
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ParamsFileError(f'{path}: cannot read {what}: {exc}') from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ParamsFileError(f'{path}: cannot read {what}: the top level is a '
                              f'{type(doc).__name__}, not a mapping of node names')
    return doc


def sections(doc: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """``{node name: ros__parameters}`` of every section that has a ``ros__parameters`` mapping."""
    out: dict[str, dict[str, Any]] = {}
    for key, entry in doc.items():
        if isinstance(entry, dict) and isinstance(entry.get('ros__parameters'), dict):
            out[str(key)] = entry['ros__parameters']
    return out


def node_params(source: str | os.PathLike[str] | Mapping[str, Any],
                node: str) -> dict[str, Any]:
    """The ``ros__parameters`` ``node`` gets from a file or its document: ``/**``, then its own."""
    doc = source if isinstance(source, Mapping) else read(source)
    found = sections(doc)
    params: dict[str, Any] = {}
    for key in (WILDCARD, node.lstrip('/'), '/' + node.lstrip('/')):
        params.update(found.get(key, {}))
    return params
