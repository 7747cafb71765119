# The lab's actions, for drive_script: rows [v_left m/s, v_right m/s, duration s]
# (16 s in all; from (0, 0, pi/4) with l = 0.5 m they end at (0.30234, 0.11618, -2.53142)).
# drive_script reads this file itself (parameter actions_file): ROS parameters cannot hold
# a list of rows, so do not pass it with --params-file.
drive_script:
  ros__parameters:
    actions:
      - [0.1, 0.5, 2.0]
      - [0.5, 0.1, 2.0]
      - [0.2, 0.2, 2.0]
      - [1.0, 0.0, 4.0]
      - [0.4, 0.4, 2.0]
      - [0.2, -0.2, 2.0]
      - [0.5, 0.5, 2.0]
