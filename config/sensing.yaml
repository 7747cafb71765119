# Scenario "sensing" (the lab's "Sensado"): the robot stands still at (5 m, -7 m, -pi/4) in
# odom, the laser sits on its mount (0.2 m, 0, pi) in base_link, the scan file is replayed
# and scan_to_world projects every scan into odom as a cloud.
#
# ROS 2 parameters file. Each node started by the scenario gets, in this order:
#   --params-file config/robot.yaml --params-file config/sensing.yaml
# Both lab_demo (python -m planar_robot.lab.demo) and launch/lab.launch.py read this file:
# `lab_scenario` (no such node runs) says which executables make the scenario; its keys are
# described in planar_robot/lab/scenario.py.
lab_scenario:
  ros__parameters:
    description: robot still at (5, -7, -pi/4), laser on its mount, scan replayed, clouds in odom
    order: 1              # lab_demo runs the scenarios in this order
    topics: [/odom, /tf, /tf_static, /scan, /cloud]  # recorded before it starts
    nodes: [diffdrive_sim, scan_replayer, scan_to_world]
    driver: ''            # no driver: nothing moves
    min_clouds: 10        # lab_demo records until this many clouds have been published
    analyses: [sensing]   # lab_demo: robot, laser and cloud vs the configured pose and mount

diffdrive_sim:
  ros__parameters:
    initial_pose: [5.0, -7.0, -0.7853981633974483]   # [x m, y m, theta rad] in odom
    publish_rate: 50.0                               # Hz: odom, /tf, joint_states

scan_replayer:
  ros__parameters:
    # scan_file: default share/planar_robot/data/laserscan.dat (the installed copy)
    publish_rate: 10.0                               # Hz
    frame_id: laser
    base_frame: base_link
    mount: [0.2, 0.0, 3.141592653589793]             # laser in base_link [x m, y m, yaw rad]
    angle_min: -1.5707963267948966                   # first beam (rad, laser frame)
    angle_max: 1.5707963267948966                    # last beam: FOV pi
    range_min: 0.02                                  # m; valid iff range_min <= r <= range_max
    range_max: 30.0

scan_to_world:
  ros__parameters:
    global_frame: odom
    wait_timeout: 0.5                                # s a scan may wait for its transforms
