# ROS 2 parameters of the hwm_sim nodes, with their defaults: start a node with
#   sim_node --ros-args --params-file config/ros_params.yaml
# GENERATED from hwm_bridge/params.py by `python -m hwm_bridge.params --write`: edit the defaults
# there.  Defaults that come from the machine config (config/lg_wd8990tds.yaml, or config_file)
# are listed as comments; set them here only to override the config.
# "/**/" makes each section apply in any namespace (launch argument namespace:=...).
# use_sim_time: every node but sim_node follows /clock; sim_node owns it and never uses sim time.
/**/sim_node:
  ros__parameters:
    config_file: ""
    # model: from config simulation.model
    # step_s: from config simulation.step_s
    # publish_rate_hz: from config simulation.output_rate_hz
    tick_rate_hz: 100.0
    start_time_ns: 0
    real_time_factor: 1.0
    # speed_rpm: from config drum.speed_rpm
    # spinup_tau_s: from config drum.spinup_tau_s
    programme_file: ""
    autostart: true
    stop_ramp_s: 5.0
    duration_s: 0.0
    command_timeout_s: 0.5
    stability_rate_hz: 10.0
    wait_for_subscribers: 0
    wait_for_controller: false
    wait_timeout_s: 10.0

/**/sensor_bridge:
  ros__parameters:
    use_sim_time: true
    config_file: ""
    # model: from config simulation.model
    # seed: from config sensors.seed
    # truth_rate_hz: from config simulation.output_rate_hz
    run_id: sim
    # speed_setpoint_rpm: from config drum.speed_rpm
    notes: ""
    start_time_ns: 0
    tick_rate_hz: 100.0
    wait_for_subscribers: 0
    wait_timeout_s: 10.0

/**/control_node:
  ros__parameters:
    use_sim_time: true
    controller: passive
    tick_rate_hz: 100.0
    wait_for_subscribers: 0
    wait_timeout_s: 10.0

/**/recorder:
  ros__parameters:
    use_sim_time: true
    bag_path: ""
    report_path: ""
    topics: ""
    prefixes: /hwm/,/rig/,/clock,/tf,/robot_description
    depth: 0
    max_file_size_mb: 0.0
    max_file_duration_s: 10.0
    run_info_timeout_s: 5.0
    config_file: ""
    compress: false
    tick_rate_hz: 100.0

/**/player:
  ros__parameters:
    bag_path: ""
    rate: 1.0
    loop: false
    start_offset_s: 0.0
    publish_clock: true
    topics: ""
    wait_for_subscribers: 0
    wait_timeout_s: 10.0
    exit_when_done: true
    tick_rate_hz: 100.0
