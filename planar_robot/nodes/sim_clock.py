"""sim_clock: a simulated clock on ``/clock``, faster (or slower) than real time.

Parameters and the ``keep_up_with`` gates: README.md ("sim_clock", "Faster than real time").
The pacing and the gates are ``sim_time``'s (``ClockPacer``, ``gates_limit``). Paused or held,
it republishes the same time every ``REPUBLISH`` s of wall time, so late joiners know it.
"""

from __future__ import annotations

from collections.abc import Sequence
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_srvs.srv import SetBool

from planar_robot import adapters
from planar_robot._typing import SECOND_NS
from planar_robot.msgtypes import import_message_class
from planar_robot.nodes.common import Param, declare_all, require, run, spin_on
from planar_robot.qos import CLOCK, subscription_qos
from planar_robot.sim_time import (
    ClockPacer,
    Gate,
    GateSpecError,
    gates_limit,
    header_stamp_ns,
    parse_gate,
)

REPUBLISH = 0.05
"""Seconds of wall time between two messages of a paused or held clock."""
EXECUTOR = 'events'
"""The EventsExecutor: steady-clock timers at a fraction of the other's CPU (README.md)."""
END_LINGER = 0.5
"""Seconds of wall time the end is republished before the exit (for a reader that missed one)."""
PARAMETERS = (
    Param('real_time_factor', 1.0, 'sim seconds per wall second (0 = as fast as the '
          'keep_up_with gates allow)', read_only=True, min_value=0.0, max_value=1e6),
    Param('step', 0.001, 'sim time resolution: every published time is start + k * step (s)',
          read_only=True, min_value=1e-9, max_value=3600.0),
    Param('start', 0.0, 'first sim time published (s)', read_only=True, min_value=0.0,
          max_value=2.0**31),
    Param('duration', 0.0, 'stop at start + duration and exit 0 (s); 0 = run until stopped',
          read_only=True, min_value=0.0),
    Param('max_rate', 1000.0, 'most /clock messages per wall second (Hz)', read_only=True,
          min_value=1.0, max_value=100_000.0),
    Param('gate_timeout', 0.0, 'wall seconds a gate may hold the clock still with no new '
          'message before it is passed over until its next one, with a warning (a lost '
          'message, a node that will not speak); the other gates keep holding; 0 = hold for '
          'ever', read_only=True, min_value=0.0, max_value=3600.0),
    Param('paused', False, 'start paused (resume with ~/set_paused data:=false)',
          read_only=True),
    Param('keep_up_with', [''], "gates: 'topic:lead_s' (lead > 0: at most this far ahead of "
          "the topic's newest header stamp; < 0: at least this far behind it); '' = none",
          read_only=True),
)


class SimClock(Node):
    """Publishes the paced, gated sim time on ``/clock``."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sim_clock', **kwargs)
        v = declare_all(self, PARAMETERS)
        require(not self.get_parameter('use_sim_time').value, 'use_sim_time',
                'the clock source itself runs on the wall clock')
        step_ns = round(v['step'] * SECOND_NS)
        require(step_ns >= 1, 'step', f'must be at least 1 ns, got {v["step"]}')
        self.pacer = ClockPacer(round(v['start'] * SECOND_NS), step_ns,
                                v['real_time_factor'], round(v['duration'] * SECOND_NS))
        self.gates: list[Gate] = []
        for spec in v['keep_up_with']:
            if spec:
                try:
                    gate = parse_gate(spec)
                except GateSpecError as exc:
                    require(False, 'keep_up_with', str(exc))
                gate.topic = self.resolve_topic_name(gate.topic)
                self.gates.append(gate)
        self.paused = bool(v['paused'])
        self.gate_timeout = float(v['gate_timeout'])
        self.exit_status: int | None = None
        self._subscribed: set[str] = set()
        self._pub = self.create_publisher(ClockMsg, '/clock', CLOCK)
        self._last_sent = -1
        self._last_wall = 0.0
        self._end_wall: float | None = None
        self.create_service(SetBool, '~/set_paused', self.on_set_paused)
        self._period_ns = round(SECOND_NS * max(
            1.0 / v['max_rate'],
            v['step'] / v['real_time_factor'] if v['real_time_factor'] else 0.0))
        self._wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self._tick_period_ns() / SECOND_NS, self.tick,
                                        clock=self._wall_clock)
        self.create_timer(0.2, self.discover, clock=self._wall_clock)
        factor = v['real_time_factor']
        self.get_logger().info(
            f'/clock from {v["start"]:g} s, factor {factor:g}' + (' (as fast as the gates '
                                                                  'allow)' if not factor else '')
            + f', step {v["step"]:g} s' + (f', for {v["duration"]:g} s' if v['duration'] else '')
            + (', keeping up with ' + ', '.join(f'{g.topic} ({g.lead_ns / SECOND_NS:+g} s)'
                                                for g in self.gates) if self.gates else '')
            + (', paused' if self.paused else ''))

    def discover(self) -> None:
        """Subscribe to each gate's topic once it has a publisher (its type is known then)."""
        for gate in self.gates:
            if gate.topic in self._subscribed:
                continue
            infos = self.get_publishers_info_by_topic(gate.topic)
            if not infos:
                continue
            cls = import_message_class(infos[0].topic_type)
            if cls is None:
                self.get_logger().error(f'keep_up_with {gate.topic}: type '
                                        f'{infos[0].topic_type} cannot be imported; not gated')
                self._subscribed.add(gate.topic)
                continue
            self.create_subscription(
                cls, gate.topic, lambda raw, g=gate: self._on_message(g, raw),
                subscription_qos([i.qos_profile for i in infos], 1000), raw=True)
            self._subscribed.add(gate.topic)

    def _on_message(self, gate: Gate, raw: bytes) -> None:
        try:
            gate.saw(header_stamp_ns(raw))
        except ValueError as exc:
            self.get_logger().warning(f'keep_up_with {gate.topic}: {exc}', once=True)

    def limit_ns(self, wall_s: float) -> int | None:
        """The lowest limit of the gates that hold now (None: none); timed-out ones passed over."""
        active = [gate.topic in self._subscribed and self.count_publishers(gate.topic) > 0
                  for gate in self.gates]
        limit, passed = gates_limit(self.gates, active, self.pacer.now_ns, wall_s,
                                    self.gate_timeout)
        for gate in passed:
            newest = ('none yet' if gate.newest_ns is None
                      else f'{gate.newest_ns / SECOND_NS:.3f} s')
            self.get_logger().warning(
                f'{gate.topic} held the clock at {self.pacer.now_ns / SECOND_NS:.3f} s for '
                f'{self.gate_timeout:g} s of wall time with no new message (newest stamp: '
                f'{newest}): going on without it until its next message')
        return limit

    def tick(self) -> None:
        """Publish the next time (or the same one again, now and then, while held)."""
        if self.exit_status is not None:
            return
        now = time.monotonic()
        if self.paused:
            self.pacer.hold()
        else:
            self.pacer.advance(time.monotonic_ns(), self.limit_ns(now))
        if self.pacer.now_ns != self._last_sent or now - self._last_wall >= REPUBLISH:
            self._pub.publish(ClockMsg(clock=adapters.ns_to_stamp(self.pacer.now_ns)))
            self._last_sent, self._last_wall = self.pacer.now_ns, now
        if self.pacer.finished:
            if self._end_wall is None:
                self._end_wall = now
                self.get_logger().info(f'reached the end, {self.pacer.now_ns / SECOND_NS:g} s')
            elif now - self._end_wall >= END_LINGER:
                self.exit_status = 0

    def _tick_period_ns(self) -> int:
        """The tick's period: the clock's own running, half of ``REPUBLISH`` paused."""
        return round(SECOND_NS * REPUBLISH / 2) if self.paused else self._period_ns

    def on_set_paused(self, request: SetBool.Request, response: SetBool.Response,
                      ) -> SetBool.Response:
        """Pause (``data`` true) or resume."""
        was_paused, self.paused = self.paused, bool(request.data)
        if self.paused != was_paused:
            self._timer.timer_period_ns = self._tick_period_ns()
            self._timer.reset()         # the new period from now (resumed: a tick one away)
        response.success = True
        response.message = (f'{"paused" if self.paused else "running"} at '
                            f'{self.pacer.now_ns / SECOND_NS:.9f} s')
        self.get_logger().info(response.message)
        return response


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``sim_clock --ros-args -p real_time_factor:=20.0``."""
    return run(SimClock, args,
               spin=lambda node: spin_on(node, EXECUTOR, done=lambda: node.exit_status))


if __name__ == '__main__':
    raise SystemExit(main())
