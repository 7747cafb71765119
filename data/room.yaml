# The room the project's data/laserscan.dat is ray-cast in (tools/make_laserscan.py).
#
# Modelled on the lab's own scan (Práctica 1, "Sensado"): seen from the lab's pose, that
# scan shows a wall 1.16 m to the robot's left, running parallel to its heading, a far wall
# 9.75 m behind it, clutter 0.5 m to its right and "some objects" between x = -2..0 and
# y = -11..-6 (odom). So the room is drawn in its own frame, aligned with the robot:
#
#   pose: the room frame is the robot's base_link at the lab pose (5, -7, -pi/4) in odom:
#         x = the robot's heading, y = its left. Metres and radians.
#   The laser is mounted at (0.2, 0, pi) on the robot: at (0.2, 0) here, looking back
#   (-x); its 361 beams sweep from the left (+y, beam 0) through -x (beam 180) to the
#   right (-y, beam 360).
#
#   4 walls: the rectangle x in [-9.55, 2.0], y in [-7.5, 1.16]: the left wall is 1.16 m
#   from the laser (beam 0), the back wall 9.75 m (beam 180), the front wall never seen.
#   4 boxes: a cabinet just right of the robot (0.5 m from the laser, the last 44 beams);
#   two crates 5-6 m away on the right, where the lab saw its objects (odom x -2..0,
#   y -11..-6); a shelf in the back-right corner. Ranges run from 0.50 to 11.32 m.
#
# walls: segments [[x1, y1], [x2, y2]] in the room frame
# boxes: rectangles, center [x, y], size [sx, sy] (along the box's own x and y), yaw
name: lab_room
frame: odom
pose: [5.0, -7.0, -0.7853981633974483]   # [x, y, -pi/4] in odom
walls:
  - [[2.0, 1.16], [-9.55, 1.16]]      # left, along the robot
  - [[-9.55, 1.16], [-9.55, -7.5]]    # back, 9.75 m behind the laser
  - [[-9.55, -7.5], [2.0, -7.5]]      # right
  - [[2.0, -7.5], [2.0, 1.16]]        # front (behind the laser: never seen)
boxes:
  - {center: [0.3, -0.8], size: [0.6, 0.6], yaw: 0.0}       # cabinet, right of the robot
  - {center: [-4.6, -3.6], size: [0.6, 0.6], yaw: 0.0}      # crate
  - {center: [-3.0, -4.6], size: [0.6, 1.0], yaw: 0.3}      # crate, turned
  - {center: [-8.65, -6.4], size: [1.2, 1.6], yaw: 0.0}     # shelf in the back-right corner
