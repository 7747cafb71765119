# The survey's route, for drive_script: rows [v_left m/s, v_right m/s, duration s] (11 s).
# With l = 0.5 m, from the room frame's (-1.5, -1.0, pi) (config/survey.yaml's initial_pose
# in odom): a straight run, an arc at 1 m/s turning at 1.6 rad/s, a spin
# in place, another arc, a straight run, a reversal and an arc driven backwards. The robot
# stays inside the room, base and laser more than 1 m from every wall and box
# (test_lab_scenario checks it).
# drive_script reads this file itself (parameter actions_file): do not pass it with
# --params-file.
drive_script:
  ros__parameters:
    actions:
      - [0.8, 0.8, 2.0]      # straight, 0.8 m/s
      - [0.6, 1.4, 1.0]      # arc left: v = 1 m/s, w = 1.6 rad/s (R = 0.625 m)
      - [1.0, 1.0, 0.5]      # straight, 1 m/s
      - [-0.4, 0.4, 2.0]     # spin in place, 1.6 rad/s
      - [0.6, 1.4, 1.0]      # arc left again
      - [1.0, 1.0, 2.0]      # straight, 1 m/s
      - [-0.8, -0.8, 1.5]    # reversal: straight back at 0.8 m/s
      - [-1.4, -0.6, 1.0]    # arc driven backwards: v = -1 m/s, w = 1.6 rad/s
