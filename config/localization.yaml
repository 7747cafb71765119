# Scenario "localization": the survey's route (config/survey_actions.yaml, 11 s) with odometry
# that drifts (diffdrive_sim's error model: dead reckoning ends about 0.4 m and 18 deg off the
# truth), laser_sim casting from the true pose (ground_truth), and the localizer matching
# every scan against the room (data/room.yaml) to publish map -> odom. Its start pose is
# given 0.5 m and 20 deg off the truth. From the bag, lab_demo measures the localized
# base_link (map -> odom -> base_link, on /tf) and dead reckoning (odom -> base_link)
# against ground truth over the run.
#
# ROS 2 parameters file. Each node started by the scenario gets, in this order:
#   --params-file config/robot.yaml --params-file config/localization.yaml
# `lab_scenario` (no such node runs): its keys are described in planar_robot/lab/scenario.py.
lab_scenario:
  ros__parameters:
    description: the survey route with drifting odometry, the localizer correcting it on the room
    order: 4
    topics: [/odom, /tf, /tf_static, /scan, /ground_truth, /pose]
    nodes: [diffdrive_sim, laser_sim, localizer]
    driver: drive_script
    actions_file: survey_actions.yaml
    settle: 0.5           # s after the last action: the last scans localized
    analyses: [localization]
    figure_prefix: localization_

diffdrive_sim:
  ros__parameters:
    # The survey's start: the room frame's (-1.5, -1.0, pi) in odom = map at the start.
    initial_pose: [3.232233047033631, -6.646446609406726, 2.356194490192345]
    publish_rate: 50.0
    world_frame: map
    # UMBmark-style systematic errors and wheel-travel noise (README, "Drift and
    # localization"; tools/drift_on_route.py says what they do on this route).
    odom_left_radius_error: 0.01
    odom_right_radius_error: -0.01
    odom_separation_error: 0.02
    odom_wheel_noise: 0.01
    odom_noise_seed: 26

laser_sim:
  ros__parameters:
    pose_source: ground_truth                        # the room stays put when odometry errs
    scan_rate: 10.0
    frame_id: laser
    base_frame: base_link
    mount: [0.2, 0.0, 3.141592653589793]
    beams: 361
    angle_min: -1.5707963267948966
    angle_max: 1.5707963267948966
    range_min: 0.02
    range_max: 30.0
    range_noise_stddev: 0.01                         # m: a real laser's noise
    seed: 26

localizer:
  ros__parameters:
    # map_file: default share/planar_robot/data/room.yaml (the room as segments)
    map_frame: map
    global_frame: odom                               # the odometry frame scans are looked up in
    # base_link's start in map, off the truth by (0.3, -0.4) m and +20 deg
    initial_pose: [3.532233047033631, -7.046446609406726, 2.705260340591211]
    search_radius: 0.6                               # m: the first match looks this far
    search_angle: 0.4363323129985824                 # rad (25 deg)

drive_script:
  ros__parameters:
    start_delay: 0.5
    lead_time: 0.5
    stream_rate: 20.0
