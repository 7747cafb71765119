"""Assets for Foxglove clients: ``package://`` URIs (a URDF's meshes) read from share dirs.

As foxglove_bridge's default ``asset_uri_allowlist``: model and image files inside a
package's share directory (no ``..``, no link out of it); anything else is not found.
"""

from __future__ import annotations

from pathlib import Path
import re

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

ASSET_SUFFIXES = frozenset({
    '.dae', '.fbx', '.glb', '.gltf', '.jpeg', '.jpg', '.mtl', '.obj', '.png', '.stl', '.tif',
    '.tiff', '.urdf', '.webp', '.xacro'})
"""File types served (foxglove_bridge's allowlist)."""
_PACKAGE_URI = re.compile(r'package://([A-Za-z0-9_]+)/([-\w%./]+)')


def asset_path(uri: str) -> Path | None:
    """The file ``uri`` names, if it may be served; else None."""
    found = _PACKAGE_URI.fullmatch(uri)
    if found is None or '..' in uri:
        return None
    package, relative = found.groups()
    try:
        share = Path(get_package_share_directory(package)).resolve()
    except (PackageNotFoundError, ValueError):
        return None
    path = (share / relative).resolve()
    if not path.is_relative_to(share) or path.suffix.lower() not in ASSET_SUFFIXES:
        return None
    return path if path.is_file() else None


def package_asset(uri: str) -> bytes | None:
    """The bytes of asset ``uri`` (a ``foxglove.AssetHandler``); None: not found."""
    path = asset_path(uri)
    return path.read_bytes() if path is not None else None
