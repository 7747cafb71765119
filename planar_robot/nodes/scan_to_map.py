"""scan_to_map: integrate each ``LaserScan`` into a log-odds occupancy grid (``OccupancyGrid``).

Topics, services and parameters: README.md ("Nodes", "scan_to_map"). The frame chain is
``scan_lookup.ScanLookup``'s; the map's rules are ``occupancy.OccupancyMap``'s; saving is
``map_io``'s (nav2 map_saver's format; a failed save keeps any file already there).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from nav_msgs.msg import MapMetaData, OccupancyGrid
from nav_msgs.srv import GetMap
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Trigger

from planar_robot import adapters
from planar_robot.map_io import FREE_THRESH, OCCUPIED_THRESH, GridMap, MapFileError, save_map
from planar_robot.nodes.common import ConfigError, Param, declare, declare_all, require, run
from planar_robot.nodes.scan_lookup import (
    BadScan,
    ScanFrames,
    ScanLookup,
    declare_lookup_parameters,
)
from planar_robot.occupancy import MapConfig, MapConfigError, OccupancyMap, config_from, scan_rays
from planar_robot.qos import MAP

MAX_RATE = 100.0
"""Hz: the highest ``publish_rate``."""


_D = MapConfig()
MAP_PARAMETERS = (
    Param('resolution', _D.resolution, 'cell side (m)', read_only=True, min_value=1e-4,
          max_value=100.0),
    Param('hit', _D.hit, "log-odds added to a beam's hit cell (> 0)", read_only=True,
          min_value=0.0, max_value=100.0),
    Param('miss', _D.miss, 'log-odds added to each cell a beam passes (< 0)', read_only=True,
          min_value=-100.0, max_value=0.0),
    Param('min_logodds', _D.min_logodds, "lower clamp of a cell's log-odds (< 0)",
          read_only=True, min_value=-1000.0, max_value=0.0),
    Param('max_logodds', _D.max_logodds, "upper clamp of a cell's log-odds (> 0)",
          read_only=True, min_value=0.0, max_value=1000.0),
    Param('size', [0.0, 0.0], 'fixed map [width m, height m] from origin; [0, 0]: the map grows',
          read_only=True),
    Param('origin', [0.0, 0.0], "[x m, y m] in global_frame: a fixed map's lower-left corner, "
          'or a lattice point of a growing map', read_only=True),
    Param('max_cells', _D.max_cells, 'largest map (cells, 13 bytes each); a scan growing it '
          'beyond is dropped', read_only=True, min_value=1, max_value=10**9, integer=True),
)
"""The map's parameters, named as ``MapConfig``'s fields."""


def declare_map_config(node: Node) -> MapConfig:
    """Declare ``MAP_PARAMETERS``; the checked ``MapConfig`` (``ConfigError`` names a bad one)."""
    try:
        return config_from(declare_all(node, MAP_PARAMETERS))
    except MapConfigError as exc:
        hint = ' ([0, 0] for a growing map)' if exc.field == 'size' else ''
        raise ConfigError(f'parameter {exc.field!r}: {exc.detail}{hint}') from None


class ScanToMap(Node):
    """LaserScan in, OccupancyGrid in the global frame out (latched, at a rate, on demand)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('scan_to_map', **kwargs)
        params = declare_lookup_parameters(self)
        self.global_frame = params.global_frame
        self.config = declare_map_config(self)
        self.free_no_return = declare(self, 'free_no_return', False,
                                      'beams with no return (+inf) clear the cells up to '
                                      'range_max', read_only=True)
        rate = declare(self, 'publish_rate', 1.0, 'map publications per second at most (Hz)',
                       read_only=True, min_value=0.0, max_value=MAX_RATE)
        require(rate > 0.0, 'publish_rate', f'must be positive (the map is also on the '
                f'~/map service), got {rate}')
        self.save_path = declare(self, 'save_path', '',
                                 'where ~/save_map and save_on_exit write the map: '
                                 '<save_path>.yaml + .pgm (nav2 map_saver format)')
        self.save_on_exit = declare(self, 'save_on_exit', False,
                                    'save the map to save_path when the node stops',
                                    read_only=True)
        self.occupied_thresh = declare(self, 'occupied_thresh', OCCUPIED_THRESH,
                                       'saved maps: cells >= 100 x this are occupied',
                                       read_only=True, min_value=0.0, max_value=1.0)
        self.free_thresh = declare(self, 'free_thresh', FREE_THRESH,
                                   'saved maps: cells <= 100 x this are free', read_only=True,
                                   min_value=0.0, max_value=1.0)
        require(self.free_thresh < self.occupied_thresh, 'free_thresh',
                f'must be below occupied_thresh ({self.occupied_thresh}), got '
                f'{self.free_thresh}')
        require(bool(self.save_path) or not self.save_on_exit, 'save_on_exit',
                'needs a save_path')
        self.add_on_set_parameters_callback(self._check_save_path)
        self.map = OccupancyMap(self.config)
        self.stamp_ns = 0
        """The latest stamp among the integrated scans, ns (0 before the first)."""
        self.integrated = 0
        self._changed = self.config.size is not None
        self._map_pub = self.create_publisher(OccupancyGrid, 'map', MAP)
        self._meta_pub = self.create_publisher(MapMetaData, 'map_metadata', MAP)
        self.create_service(GetMap, '~/map', self.on_get_map)
        self.create_service(Trigger, '~/save_map', self.on_save_map)
        # after a clock jump the map stays (the room did not move); its stamp restarts
        self.lookup = ScanLookup(self, params, self.integrate, on_clear=self._restamp)
        self.graph = self.lookup.graph
        self.lookup.subscribe()
        self.create_timer(1.0 / rate, self.publish_map)
        c = self.config
        extent = ('growing' if c.size is None else
                  f'fixed {c.size[0]:g} x {c.size[1]:g} m from {list(c.origin)}')
        self.get_logger().info(f'mapping scans into {self.global_frame!r} at {c.resolution:g} m '
                               f'({extent}), publishing at most {rate:g} Hz')

    def integrate(self, msg: LaserScan, frames: ScanFrames) -> None:
        """Add a scan whose transforms are known to the map; ``BadScan`` if it cannot be."""
        try:
            # The graph's transforms are rigid by construction: no re-check per scan.
            rays = scan_rays(frames.ranges, msg.angle_min, msg.angle_increment, msg.range_min,
                             msg.range_max, frames.laser2global, self.free_no_return,
                             check=False)
        except ValueError as exc:
            raise BadScan(f'bad scan: {exc}') from None
        try:
            self.map.integrate(*rays)
        except ValueError as exc:
            raise BadScan(f'not integrated: {exc}') from None
        self.stamp_ns = max(self.stamp_ns, frames.stamp_ns)
        self.integrated += 1
        self._changed = True

    def grid(self) -> OccupancyGrid:
        """The current map as a message."""
        m = self.map
        return adapters.occupancy_grid(m.occupancy(), m.resolution, m.origin, self.global_frame,
                                       self.stamp_ns)

    def _restamp(self) -> None:
        self.stamp_ns = 0

    def publish_map(self) -> None:
        """Publish the map and its metadata if a scan was integrated since the last time."""
        if not self._changed:
            return
        grid = self.grid()
        self._map_pub.publish(grid)
        self._meta_pub.publish(grid.info)
        self._changed = False

    def on_get_map(self, request: GetMap.Request, response: GetMap.Response) -> GetMap.Response:
        """``~/map``: the current map (0 x 0 for a growing map before the first scan)."""
        response.map = self.grid()
        return response

    def _check_save_path(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == 'save_path':
                if p.type_ != Parameter.Type.STRING:
                    return SetParametersResult(successful=False,
                                               reason='save_path must be a string')
                if not p.value and self.save_on_exit:
                    return SetParametersResult(successful=False,
                                               reason='save_on_exit needs a save_path')
                self.save_path = p.value
        return SetParametersResult(successful=True)

    def save(self) -> str:
        """Write the current map to ``save_path``; the line saying what was written.

        Raises ``MapFileError`` (nothing written, earlier files kept) when it cannot.
        """
        if not self.save_path:
            raise MapFileError('no save_path set (ros2 param set <node> save_path PATH)')
        m = self.map
        if m.width == 0 or m.height == 0:
            raise MapFileError('the map is empty: no scan integrated yet')
        grid = GridMap(m.occupancy(), m.resolution, np.array([*m.origin, 0.0]))
        yaml_path, image_path = save_map(self.save_path, grid,
                                         occupied_thresh=self.occupied_thresh,
                                         free_thresh=self.free_thresh)
        return (f'saved {yaml_path} and {image_path.name} ({m.width} x {m.height} cells, '
                f'{self.integrated} scans)')

    def on_save_map(self, request: Trigger.Request, response: Trigger.Response
                    ) -> Trigger.Response:
        """``~/save_map``: save to ``save_path``; the response says what happened."""
        try:
            response.message = self.save()
            response.success = True
            self.get_logger().info(response.message)
        except MapFileError as exc:
            response.success = False
            response.message = f'map not saved: {exc}'
            self.get_logger().warning(response.message)
        return response

    def finish(self) -> None:
        """After spinning: save the map if ``save_on_exit`` (a failure is logged, not raised)."""
        if not self.save_on_exit:
            return
        try:
            self.get_logger().info(self.save())
        except MapFileError as exc:
            self.get_logger().error(f'map not saved at exit: {exc}')


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``scan_to_map --ros-args -p resolution:=0.05``."""
    return run(ScanToMap, args)


if __name__ == '__main__':
    raise SystemExit(main())
