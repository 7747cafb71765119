# The room the project's data/laserscan.dat is ray-cast in (tools/make_laserscan.py).
#
# World frame `odom`, metres, radians. An axis-aligned room 8.5 m x 13.5 m,
# x in [-2.5, 6.0], y in [-12.5, 1.0], with four boxes standing in it.
#
# The lab's scene: the robot stands at (5, -7, -pi/4) near the east wall, the laser is
# mounted at (0.2, 0, pi) on it, so the laser sits at (5.141, -7.141) looking north-west
# (yaw 3 pi/4) and sweeps world headings pi/4 .. 5 pi/4: the near east wall (about 1.2 m at
# the first beam), the north wall and the far north-west corner (11.2 m), the west wall
# and the south wall (7.6 m at the last beam). Boxes A and B stand between x = -2 and 0,
# y = -11 and -6, where the lab's text sees "some objects" in its scan; box C is a table
# near the north wall; box D a cabinet against the east wall, 2.6 m away, at beams 53..82.
#
# walls: segments [[x1, y1], [x2, y2]]
# boxes: rectangles, center [x, y], size [sx, sy] (along the box's own x and y), yaw
name: lab_room
frame: odom
walls:
  - [[-2.5, -12.5], [6.0, -12.5]]   # south
  - [[6.0, -12.5], [6.0, 1.0]]      # east
  - [[6.0, 1.0], [-2.5, 1.0]]       # north
  - [[-2.5, 1.0], [-2.5, -12.5]]    # west
boxes:
  - {center: [-1.0, -8.0], size: [0.8, 0.8], yaw: 0.0}     # A: crate
  - {center: [-1.3, -10.3], size: [0.6, 1.0], yaw: 0.3}    # B: crate, turned
  - {center: [3.0, -1.0], size: [1.2, 0.6], yaw: 0.0}      # C: table
  - {center: [5.7, -4.0], size: [0.6, 1.2], yaw: 0.0}      # D: cabinet on the east wall
