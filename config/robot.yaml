# The robot for diffdrive_sim (ROS 2 parameters file):
#   diffdrive_sim --ros-args --params-file robot.yaml [-p initial_pose:=[0.0,0.0,0.785]]
# One "/**" section (any node name), for two reasons:
# - drive_script given the same file uses the same wheel_radius and joint names (its rad/s
#   commands are only right with the simulator's radius);
# - a plain `-p name:=value` after the file still wins (a `diffdrive_sim:` section would beat
#   it: node-specific entries override wildcard ones, whatever the order).
# publish_rate (50 Hz) and initial_pose ([0, 0, 0]) are a scenario's: set them there.
/**:
  ros__parameters:
    wheel_separation: 0.5        # m, distance between the wheels (the lab's l)
    wheel_radius: 0.05           # m
    left_wheel_joint: left_wheel_joint
    right_wheel_joint: right_wheel_joint
    odom_frame: odom
    base_frame: base_link
    cmd_timeout: 0.5             # s of silence that stops the wheels; 0 disables
    max_wheel_speed: 0.0         # m/s, 0 = no limit (faster commands are scaled down)
    max_wheel_acceleration: 0.0  # m/s^2, 0 = no limit (needs max_wheel_speed)
    acceleration_step: 0.001     # s, staircase step of an acceleration-limited ramp
    look_ahead: 1.0              # s a stamped command may come early (held until its stamp)
    look_back: 0.0               # s; 0: a late command applies on arrival (causal odometry);
                                 # > 0: one up to this late is re-integrated from its stamp
    cmd_vel_stamped: true        # cmd_vel is TwistStamped; false: plain Twist (teleop)
    pose_covariance_diagonal: [0.001, 0.001, 0.001, 0.001, 0.001, 0.01]
    twist_covariance_diagonal: [0.001, 0.001, 0.001, 0.001, 0.001, 0.01]
