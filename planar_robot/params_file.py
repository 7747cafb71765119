"""ROS 2 parameter files read as plain YAML (PyYAML, no ROS): one node's ``ros__parameters``.

A parameters file maps node names to sections; each section holds ``ros__parameters``::

    /**:                       # every node
      ros__parameters: {wheel_radius: 0.05}
    diffdrive_sim:             # one node (also written /diffdrive_sim)
      ros__parameters: {initial_pose: [0.0, 0.0, 0.785]}

``node_params`` merges them in ROS's order: ``/**`` first, then the node's own section, which
wins. Namespaced layouts (``/ns: node: ros__parameters:``) are not read.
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
    """The YAML document of ``path`` (a mapping; an empty file is ``{}``).

    Raises ``ParamsFileError`` ``'<path>: cannot read <what>: ...'`` when the file is missing,
    is not YAML or its top level is not a mapping.
    """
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
