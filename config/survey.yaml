# Scenario "survey": the robot drives a route through the lab room (config/survey_actions.yaml:
# arcs, a spin in place, a reversal; 11 s) while laser_sim scans the room live (data/room.yaml,
# the room data/laserscan.dat was cast in), each beam from the laser's pose at its own time,
# scan_to_world projects every scan into odom and scan_to_map builds an occupancy grid. From
# the bag, lab_demo measures every cloud point's distance to the room's walls, as recorded
# (arc interpolation) and re-projected with tf2's linear rule, each scan against the
# closed-form robot, and the final map against the room (precision, recall).
#
# ROS 2 parameters file. Each node started by the scenario gets, in this order:
#   --params-file config/robot.yaml --params-file config/survey.yaml
# Both lab_demo (python -m planar_robot.lab.demo) and launch/lab.launch.py read this file:
# `lab_scenario` (no such node runs) says which executables make the scenario; its keys are
# described in planar_robot/lab/scenario.py.
lab_scenario:
  ros__parameters:
    description: robot driven through the room (arcs, a spin, a reversal), live laser, clouds in odom
    order: 3              # lab_demo runs the scenarios in this order
    topics: [/odom, /tf, /tf_static, /scan, /cloud, /map]  # recorded before it starts
    nodes: [diffdrive_sim, laser_sim, scan_to_world, scan_to_map]
    driver: drive_script  # started last, once the others (and the recorder) are up
    actions_file: survey_actions.yaml  # the driver's actions (relative to this folder)
    settle: 1.5           # s after the last action: more than scan_to_map's 1 / publish_rate
    analyses: [locomotion, survey, map]  # trajectory vs closed form; clouds, map vs the room
    figure_prefix: survey_  # survey_trajectory.png, survey_motion.gif, survey_clouds.png, ...

diffdrive_sim:
  ros__parameters:
    # The room frame's (-1.5, -1.0, pi) in odom (the room is at (5, -7, -pi/4) in odom):
    # facing the room's back wall, in the open part of the room.
    initial_pose: [3.232233047033631, -6.646446609406726, 2.356194490192345]
    publish_rate: 50.0                               # Hz: odom, /tf, joint_states

laser_sim:
  ros__parameters:
    # room_file: default share/planar_robot/data/room.yaml (the installed copy)
    scan_rate: 10.0                                  # Hz; time_increment 1 / (10 * 361) s
    frame_id: laser
    base_frame: base_link
    mount: [0.2, 0.0, 3.141592653589793]             # laser in base_link [x m, y m, yaw rad]
    beams: 361
    angle_min: -1.5707963267948966                   # first beam (rad, laser frame)
    angle_max: 1.5707963267948966                    # last beam: FOV pi
    range_min: 0.02                                  # m; a closer hit reports -inf
    range_max: 30.0                                  # m; nothing within it reports +inf
    range_noise_stddev: 0.0                          # m: noise off (the walls test is exact)
    dropout_probability: 0.0

scan_to_world:
  ros__parameters:
    global_frame: odom
    wait_timeout: 0.5                                # s a scan may wait for its transforms

scan_to_map:
  ros__parameters:
    global_frame: odom
    resolution: 0.05                                 # m per cell
    publish_rate: 1.0                                # Hz: /map (latched)
    # A light miss: the room's walls run at 45 deg to the grid, so many cells hold only a
    # sliver of wall, and beams ending on the wall in the next cell would clear them with
    # the default (OctoMap's -0.4). With -0.05 a sliver cell hit once stays occupied against
    # sixteen grazing misses (0.85 - 16 * 0.05 > 0); precision is unchanged (1.0, noise off).
    # Measured at factor 1: recall 0.984 (-0.1: 0.925 with the scans on the k / 10 s grid).
    miss: -0.05

drive_script:
  ros__parameters:
    start_delay: 0.5     # s from "wheel_cmd has its subscribers" to the first action
    lead_time: 0.5       # s each stamped command is sent ahead (< the sim's look_ahead)
    stream_rate: 20.0    # Hz within an action (> 1 / the sim's cmd_timeout)
