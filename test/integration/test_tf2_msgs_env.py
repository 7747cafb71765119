"""The venv's tf2_msgs build loads in a process that inherited another environment's libraries.

A process started from another environment's ROS tools (a second venv's ``ros2 run``) keeps
that one's ``LD_LIBRARY_PATH`` and ``_ROS_WHEELS_BOOTSTRAP_COMPLETE=1``, so the wheels'
bootstrapper does not put this venv's ``lib`` on the path. The other environment here: every
library of this venv's ``lib`` but tf2_msgs' (symlinks in a folder of their own), and the
wheels' ``ros_*.libs`` folders; what is not found there comes from the RUNPATH of the build.
Only for the pip world's build (``tools/build_tf2_msgs.sh``): a ROS install's tf2_msgs is
found through its own setup files.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import sysconfig

from nav_msgs.msg import Odometry
import pytest

from planar_robot.qos import STATE
from planar_robot.testing.fixtures import collect, collect_links, wait_for

STARTUP = 15.0
"""Seconds allowed for a process to start and be discovered (discovery: up to 2.5 s)."""


def _venv_built_tf2_msgs() -> bool:
    import tf2_msgs

    return Path(tf2_msgs.__file__).resolve().is_relative_to(Path(sys.prefix).resolve())


pytestmark = pytest.mark.skipif(not _venv_built_tf2_msgs(),
                                reason="tf2_msgs is a ROS install's, not the venv's build")


@pytest.fixture
def foreign_env(ros_env: dict[str, str], tmp_path: Path) -> dict[str, str]:
    """``ros_env`` as another environment's bootstrapped tools would pass it on."""
    lib = tmp_path / 'other_env_lib'
    lib.mkdir()
    for so in sorted((Path(sys.prefix) / 'lib').glob('*.so*')):
        if not so.name.startswith('libtf2_msgs'):
            (lib / so.name).symlink_to(so.resolve())
    site = Path(sysconfig.get_paths()['purelib'])
    path = [str(lib), *sorted(str(d) for d in site.glob('ros_*.libs'))]
    return {**ros_env, 'LD_LIBRARY_PATH': os.pathsep.join(path),
            '_ROS_WHEELS_BOOTSTRAP_COMPLETE': '1'}


PUBLISHER = """
import rclpy
from tf2_msgs.msg import TFMessage
rclpy.init()
node = rclpy.create_node('tf2_msgs_env_check')
node.create_publisher(TFMessage, '/tf', 10)
print('publisher created')
node.destroy_node()
rclpy.shutdown()
"""


def test_a_tf_message_publisher_is_created(foreign_env: dict[str, str]) -> None:
    done = subprocess.run([sys.executable, '-c', PUBLISHER], env=foreign_env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == 'publisher created'


def test_diffdrive_sim_starts_and_sends_tf(foreign_env: dict[str, str], spawn, node,
                                           spin) -> None:
    odoms = collect(node, Odometry, 'odom', STATE)
    links = collect_links(node)
    sim = spawn('diffdrive_sim', env=foreign_env)
    wait_for(lambda: (odoms and links) or sim.exited() is not None, STARTUP, spin=spin)
    assert sim.exited() is None, sim.tail()
    assert ('odom', 'base_link') in {(t.header.frame_id, t.child_frame_id) for t in links}
