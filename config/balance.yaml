# balance node (BalanceSupervisor) parameters, ROS 2 parameter YAML:
#   ros2 run biped_balance balance --ros-args --params-file config/balance.yaml
# Gains (sagittal.* / frontal.*: kd, kp, kf, pd_m, dalpha_rad) can be set at run time
# (ros2 param set /balance sagittal.kf 80.0); a non-finite, out-of-range or unstable
# (Routh-Hurwitz on the linearised loop) value is refused with the reason. Everything else
# is read-only (set at start-up). Units SI; details in docs/ros.md and docs/supervisor.md.
# Keyed `/**/<node>:` (the node in any namespace): rcl applies a plain `<node>:` key to
# the node `/<node>` only, so under `-r __ns:=/robot1` or a launch namespace it would be
# silently ignored.
/**/balance:
  ros__parameters:
    # law (20): the paper's Sec. 4.2 pilot gains; frontal K_f = 90 x l_sagittal / l_frontal
    sagittal.law: gc-cop
    sagittal.kd: 0.001            # N·m·s/rad
    sagittal.kp: 20.0             # N·m/rad
    sagittal.kf: 90.0             # N·m/(m·s)
    sagittal.pd_m: 0.0            # m
    sagittal.dalpha_rad: 0.0      # rad
    frontal.law: gc-cop
    frontal.kd: 0.001
    frontal.kp: 20.0
    frontal.kf: 54.78260869565219
    frontal.pd_m: 0.0
    frontal.dalpha_rad: 0.0
    # model of each plane (the robot of config/mock_hardware.yaml)
    sagittal.body_mass_kg: 3.62
    sagittal.com_distance_m: 0.15
    sagittal.body_inertia_kgm2: 0.09869344
    sagittal.foot_mass_kg: 0.5
    sagittal.foot_half_length_m: 0.07
    sagittal.ankle_height_m: 0.065
    frontal.body_mass_kg: 3.62
    frontal.com_distance_m: 0.15
    frontal.body_inertia_kgm2: 0.12840896
    frontal.foot_mass_kg: 0.5
    frontal.foot_half_length_m: 0.115
    frontal.ankle_height_m: 0.065
    # supervisor
    hold_duration_s: 2.0
    hold_kp_nm_per_rad: 10.0
    hold_kd_nms_per_rad: 0.2
    hip_kp_nm_per_rad: 10.0
    hip_kd_nms_per_rad: 0.2
    auto_start: true
    max_input_age_s: 0.02
    fall_angle_limit_rad: 0.5
    unstable_gains: refuse
    # the CoP estimate the supervisor uses (computed from the wrenches, as cop_estimator)
    left_sole_in_base_m: [0.0, 0.075]
    right_sole_in_base_m: [0.0, -0.075]
    min_foot_force_n: 2.0
    min_total_force_n: 5.0
    edge_warning_m: 0.005
