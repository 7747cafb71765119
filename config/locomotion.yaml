# Scenario "locomotion" (the lab's "Accionamiento diferencial"): diffdrive_sim starts at
# (0, 0, pi/4) in odom and drive_script drives it through the lab's seven actions
# (config/lab_actions.yaml, 16 s; drive_script reads that file itself: parameter
# actions_file). Closed form: kinematics.simulate / pose_at from the same numbers.
#
# ROS 2 parameters file. Each node started by the scenario gets, in this order:
#   --params-file config/robot.yaml --params-file config/locomotion.yaml
# Both lab_demo (python -m planar_robot.lab.demo) and launch/lab.launch.py read this file:
# `lab_scenario` (no such node runs) says which executables make the scenario; its keys are
# described in planar_robot/lab/scenario.py. Parameters the runner sets on the command line
# (drive_script's actions_file, from lab_scenario's, and min_subscribers) are deliberately
# absent from drive_script's section.
lab_scenario:
  ros__parameters:
    description: robot from (0, 0, pi/4) driven by drive_script through the lab's 7 actions
    order: 2              # lab_demo runs the scenarios in this order
    topics: [/odom, /tf, /joint_states]  # recorded before it starts
    nodes: [diffdrive_sim]
    driver: drive_script  # started last, once the others (and the recorder) are up
    actions_file: lab_actions.yaml  # the driver's actions (relative to this folder)
    settle: 0.5           # s of odometry kept after the last action (the robot at rest)
    analyses: [locomotion]  # lab_demo: final pose and trajectory vs the closed form

diffdrive_sim:
  ros__parameters:
    initial_pose: [0.0, 0.0, 0.7853981633974483]     # [x m, y m, theta rad] in odom
    publish_rate: 50.0                               # Hz: odom, /tf, joint_states

drive_script:
  ros__parameters:
    start_delay: 0.5     # s from "wheel_cmd has its subscribers" to the first action
    lead_time: 0.5       # s each stamped command is sent ahead (< the sim's look_ahead)
    stream_rate: 20.0    # Hz within an action (> 1 / the sim's cmd_timeout)
