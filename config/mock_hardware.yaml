# Mock hardware: the simulated robot and its A/D, counter and D/A boards (hardware_bridge.mock).
# ROS 2 parameter format. Every key is optional (absent = the default shown here); an unknown
# key or a bad value is refused by hardware_bridge.mock.load_mock_config with its dotted name.
# Details: docs/mock-hardware.md.
mock_hardware:
  ros__parameters:
    seed: 0                       # seeds cell deviations, noise, encoder start counts, garbage

    # Bus layout, same format as config/hardware_bridge.yaml (the mock sends what the DBC's
    # ADC_BOARD / COUNTER_BOARD / DAC_BOARD send and reads what BRIDGE sends).
    dbc_file: biped_io_fd.dbc
    loop_rate_hz: 1000.0
    bus_names: [can0]
    buses:
      can0:
        interface: virtual
        channel: biped_fd
        fd: true
        bitrate: 1000000
        data_bitrate: 2000000     # as config/hardware_bridge.yaml: the same bus
        messages: [ADC_LOADCELLS, ENC_COUNTS, DAC_COMMAND, DAC_ACK]

    robot:
      body_mass_kg: 3.62          # everything above the ankles; + feet = 4.12 kg (paper 4.1)
      foot_mass_kg: 0.50          # both feet
      com_height_m: 0.15          # ankle axis -> body CoM
      body_inertia_sagittal_kgm2: 0.097   # M L^2 + M 0.225^2 / 12
      body_inertia_frontal_kgm2: 0.119    # M L^2 + M (0.225^2 + 0.27^2) / 12
      ankle_height_m: 0.065
      foot_com_height_m: 0.02
      gravity_mps2: 9.81
      cell_x_m: 0.07              # front/rear cells at x = +/-0.07 in the sole frame
      cell_y_m: 0.04              # left/right cells at y = +/-0.04
      sole_y_m: 0.075             # sole centres at y = +/-0.075 in base_footprint
      initial_sagittal_theta_rad: 0.0   # ankle pitch at t = 0
      initial_frontal_theta_rad: 0.0    # -ankle roll at t = 0
      start_balanced: false       # true: start in the posture the balance law settles to
      max_step_s: 0.001           # physics sub-step for longer cycles

    load_cells:                   # KYOWA LMA-A-50N class on a 16-bit A/D
      counts_per_newton: 1000.0
      offset_counts: 5000.0
      offset_spread_counts: 40.0  # per-cell offset deviation (std, seeded)
      gain_spread: 0.005          # per-cell relative gain deviation (std, seeded)
      noise_std_counts: 20.0      # 0.02 N rms

    motors:                       # D/A board, current amplifiers, Maxon RE25, encoders
      dac_full_scale_v: 10.0
      dac_bits: 16
      amplifier_a_per_v: 0.3
      torque_constant_nm_per_a: 0.0234
      rotor_inertia_kgm2: 1.08e-6
      coulomb_smoothing_radps: 0.01
      actuation_delay_cycles: 1
      watchdog_s: 0.010
      encoder_counts_per_rev: 2000
      encoder_start_counts: -1    # -1: seeded random start per counter

    # Joint-side friction (viscous + smoothed Coulomb) and gearhead efficiency. The ankle
    # friction is what lets the paper's experimental gains (Kd = 0.001 / 0.2) hold the robot.
    joints:
      left_ankle_roll: {gear_ratio: 66.0, efficiency: 0.75, viscous_nms_per_rad: 0.15, coulomb_nm: 0.03, encoder_sign: 1.0}
      right_ankle_roll: {gear_ratio: 66.0, efficiency: 0.75, viscous_nms_per_rad: 0.15, coulomb_nm: 0.03, encoder_sign: 1.0}
      left_ankle_pitch: {gear_ratio: 28.0, efficiency: 0.80, viscous_nms_per_rad: 0.15, coulomb_nm: 0.03, encoder_sign: 1.0}
      right_ankle_pitch: {gear_ratio: 28.0, efficiency: 0.80, viscous_nms_per_rad: 0.15, coulomb_nm: 0.03, encoder_sign: 1.0}
      leg_swing: {gear_ratio: 111.0, efficiency: 0.72, viscous_nms_per_rad: 0.06, coulomb_nm: 0.10, encoder_sign: 1.0}
      lateral_sway: {gear_ratio: 111.0, efficiency: 0.72, viscous_nms_per_rad: 0.06, coulomb_nm: 0.10, encoder_sign: 1.0}

    # Ground and pushes: a number (constant) or {times_s: [...], values_rad|values_n: [...]},
    # piecewise linear, constant outside. ground_pitch + = toe down (the paper's upward
    # 0.11 rad slope is -0.11); ground_roll + = left side up; pushes in N at the body CoM.
    scenario:
      ground_pitch: 0.0
      ground_roll: 0.0
      push_x: 0.0
      push_y: 0.0
      push_z: 0.0
      # The paper's Sec. 4.2 experiment (with robot.start_balanced: true, pitch 0.1576 rad):
      # ground_pitch: {times_s: [0.0, 10.0, 10.5], values_rad: [-0.11, -0.11, 0.0]}

    # Faults, by any name: kind, target, start_s [, end_s, count, level, delay_cycles, mode,
    # unknown_id]. Example:
    # faults:
    #   heel_cell_stuck: {kind: stuck_cell, target: left_rear_left, start_s: 5.0}
    #   lost_command: {kind: drop_frame, target: DAC_COMMAND, start_s: 3.0, count: 1}
    faults: {}
