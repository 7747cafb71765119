"""live_assets: which package:// URIs a client may fetch (an ament prefix made in tmp_path)."""

from __future__ import annotations

from pathlib import Path

import pytest

from planar_robot.live_assets import asset_path, package_asset


@pytest.fixture
def share(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``robot_pkg``'s share dir on an ament prefix of its own, with a mesh and a secret."""
    marker = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'robot_pkg'
    marker.parent.mkdir(parents=True)
    marker.touch()
    share = tmp_path / 'share' / 'robot_pkg'
    (share / 'meshes').mkdir(parents=True)
    (share / 'meshes' / 'base.stl').write_bytes(b'solid base')
    (share / 'secret.yaml').write_text('key: 1')
    (tmp_path / 'outside.stl').write_bytes(b'outside')
    (share / 'meshes' / 'link.stl').symlink_to(tmp_path / 'outside.stl')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    return share


def test_a_mesh_of_a_package_is_served(share: Path) -> None:
    assert package_asset('package://robot_pkg/meshes/base.stl') == b'solid base'
    assert asset_path('package://robot_pkg/meshes/base.stl') == (
        share / 'meshes' / 'base.stl').resolve()


@pytest.mark.parametrize('uri', [
    'package://robot_pkg/secret.yaml',              # not a model or image file
    'package://robot_pkg/../robot_pkg/meshes/base.stl',  # '..'
    'package://robot_pkg/meshes/link.stl',          # a link out of the share dir
    'package://robot_pkg/meshes/none.stl',          # no such file
    'package://no_such_pkg/meshes/base.stl',        # no such package
    'file:///etc/passwd.png',                       # not package://
])
def test_anything_else_is_not_found(share: Path, uri: str) -> None:
    assert package_asset(uri) is None
