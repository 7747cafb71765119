"""Benchmark: what the wheel links on /tf cost the simulator and every planar /tf listener.

diffdrive_sim sends ``odom -> base_link`` and, with its robot model (``publish_robot_model``,
the default), the two wheel links in the same ``TFMessage``. Per message, in one process:

A. the simulator's side: the links built (``adapters``) and the message serialized, as
   ``FrameBroadcaster.send`` hands it to rmw, with and without the wheels;
B. a listener's side (scan_to_world, laser_sim, scan_to_map): the CDR bytes deserialized
   into a ``TFMessage`` (what rclpy does before the callback) and ``FrameListener``'s
   callback on a real node (the planar link into a ``FrameGraph``; the wheel links tried and
   left out, logged once), with and without the wheels.

Prints microseconds of CPU per message (best of several repeats) and the ratios; asserts
nothing. Run: ``source setup.bash && python bench/bench_robot_model.py``.
No DDS traffic: the node is never spun (a private domain id, loopback, all the same).
"""

from __future__ import annotations

import os
import time
import timeit

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from planar_robot import adapters  # noqa: E402
from planar_robot.frames import FrameGraph  # noqa: E402
from planar_robot.nodes.tf import FrameListener  # noqa: E402
from planar_robot.robot_model import RobotGeometry, axle_rotation, wheel_offsets  # noqa: E402
from planar_robot.testing.fixtures import claim_domain_id  # noqa: E402

PERIOD_NS = 20_000_000
"""50 Hz, the simulator's default rate."""
REPEAT, NUMBER = 7, 500
OFFSETS = wheel_offsets(RobotGeometry(0.5, 0.05))
"""The lab robot's axles in base_link (computed once, as the publisher does)."""


def links(k: int, wheels: bool) -> list:
    """The links of sample ``k``: the robot on an arc, its wheels turning."""
    stamp = k * PERIOD_NS
    out = [adapters.pose_to_transform(np.array([0.01 * k, 0.002 * k, 0.003 * k]), 'odom',
                                      'base_link', stamp)]
    if wheels:  # as RobotModelPublisher.wheel_links builds them
        q = axle_rotation(np.array([0.2 * k, 0.3 * k]))
        out += [adapters.transform(OFFSETS[0], q[0], 'base_link', 'left_wheel', stamp),
                adapters.transform(OFFSETS[1], q[1], 'base_link', 'right_wheel', stamp)]
    return out


def best(fn, number: int = NUMBER) -> float:
    """Best of ``REPEAT`` repeats, microseconds of this process's CPU per call.

    CPU time, not wall time: on a shared machine the wall clock also counts the time the
    process waited for a core.
    """
    return min(timeit.repeat(fn, number=number, repeat=REPEAT,
                             timer=time.process_time)) / number * 1e6


def measure(node: object, wheels: bool) -> tuple[float, float]:
    """(sim, listener) microseconds per message, with or without the wheel links."""
    counter = iter(range(1, 10**9))
    send = best(lambda: serialize_message(adapters.tf_message(links(next(counter), wheels))))
    data = [serialize_message(adapters.tf_message(links(k, wheels)))
            for k in range(1, REPEAT * NUMBER + 2)]
    listener = FrameListener(node, FrameGraph())
    # the first one logs the wheel links once; the rest is the steady state
    listener._on_tf(deserialize_message(data[0], TFMessage), False)
    feed = iter(data[1:])
    receive = best(lambda: listener._on_tf(deserialize_message(next(feed), TFMessage), False))
    return send, receive


def main() -> int:
    """Time both sides with and without the wheels; print the table."""
    with claim_domain_id() as domain_id:
        context = Context()
        rclpy.init(context=context, domain_id=domain_id)
        try:
            node = rclpy.create_node('bench_robot_model', context=context)
            rows = [(wheels, *measure(node, wheels)) for wheels in (False, True)]
            node.destroy_node()
        finally:
            context.try_shutdown()
    print('per /tf message (us of CPU, best of 7 x 500)   sim: build + serialize   listener: '
          'deserialize + FrameListener')
    for wheels, send, receive in rows:
        label = 'odom -> base_link + 2 wheel links' if wheels else 'odom -> base_link only'
        print(f'  {label:36s} {send:8.1f} {receive:12.1f}')
    (_, s0, r0), (_, s1, r1) = rows
    print(f'  ratio (with / without wheels)        {s1 / s0:8.2f} {r1 / r0:12.2f}')
    print(f'  at 50 Hz on a clock 20x faster (1000 msg/s): + {(r1 - r0) * 0.1:.1f} % of a '
          f'core per listener, + {(s1 - s0) * 0.1:.1f} % for the sim')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
