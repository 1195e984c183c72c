# Hardware bridge parameters (ROS 2 parameter YAML). Classic CAN, 1 Mbit/s, split over two buses
# (one bus would carry 102 % of its time: refused). Frame layout: config/biped_io_classic.dbc.
# Units: SI (m, N, N·m, rad, s).
hardware_bridge:
  ros__parameters:
    dbc_file: biped_io_classic.dbc
    loop_rate_hz: 1000.0
    bus_names: [can0, can1]
    buses:
      can0:                       # sensors: A/D + counter boards
        interface: socketcan
        channel: can0
        fd: false
        bitrate: 1000000
        load_budget_percent: 70.0
        messages: [ADC_LOADCELLS_A, ADC_LOADCELLS_B, ADC_LOADCELLS_C, ENC_COUNTS_A, ENC_COUNTS_B]
      can1:                       # D/A board: commands and acknowledgements
        interface: socketcan
        channel: can1
        fd: false
        bitrate: 1000000
        load_budget_percent: 70.0
        messages: [DAC_COMMAND_A, DAC_COMMAND_B, DAC_ACK]

    # Which DBC signal carries which joint / cell (orders = the name lists).
    joint_names: [left_ankle_roll, right_ankle_roll, left_ankle_pitch, right_ankle_pitch,
                  leg_swing, lateral_sway]
    encoder_signals: [ENC_L_ANKLE_ROLL, ENC_R_ANKLE_ROLL, ENC_L_ANKLE_PITCH, ENC_R_ANKLE_PITCH,
                      ENC_LEG_SWING, ENC_LATERAL_SWAY]
    dac_signals: [DAC_L_ANKLE_ROLL, DAC_R_ANKLE_ROLL, DAC_L_ANKLE_PITCH, DAC_R_ANKLE_PITCH,
                  DAC_LEG_SWING, DAC_LATERAL_SWAY]
    dac_ack_message: DAC_ACK
    cell_names: [left_front_left, left_front_right, left_rear_left, left_rear_right,
                 right_front_left, right_front_right, right_rear_left, right_rear_right]
    cell_signals: [LC_L_FL, LC_L_FR, LC_L_RL, LC_L_RR, LC_R_FL, LC_R_FR, LC_R_RL, LC_R_RR]

    load_cells:
      newtons_per_count: 0.001      # KYOWA LMA-A-50N class: 1000 counts/N, 50 N rated
      offset_counts: 5000.0         # replaced by tare (mean of tare_samples unloaded samples)
      tare_samples: 200
      tare_max_force_n: 5.0         # tare refused above this total force (feet must be unloaded)
      # cell positions in the sole frame (left_sole / right_sole: origin under the ankle)
      x_in_sole_m: [0.07, 0.07, -0.07, -0.07, 0.07, 0.07, -0.07, -0.07]
      y_in_sole_m: [0.04, -0.04, 0.04, -0.04, 0.04, -0.04, 0.04, -0.04]
      dead_low_counts: 0            # a cell at or below this (amplifier rail) ...
      dead_high_counts: 65535       # ... or at/above this (full scale) ...
      dead_cycles: 3                # ... for this many samples in a row is dead
      stuck_cycles: 50              # identical counts this many samples while another cell varies
                                    # (or all cells of one frame identical: frozen board)
      rail_margin_counts: 655       # within 655 counts (1 %) of a rail counts as at the rail

    encoders:
      counts_per_motor_rev: 2000    # 500 CPT x4 quadrature (Maxon RE25)
      gear_ratio: [66.0, 66.0, 28.0, 28.0, 111.0, 111.0]
      sign: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      zero_offset_rad: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      # fastest plausible joint speed: a frame whose encoder step exceeds
      # ceil(speed * counts_per_rad / loop_rate_hz) per sample period since the joint's last
      # accepted sample (cycles, board frames or stamps: most) is dropped (fault
      # encoder_jump): 179 counts (pitch, gear 28), 421 (roll, 66), 707 (swing, sway, 111)
      # at 20 rad/s, 1 kHz. (~3x a falling robot's ankle speed.)
      max_joint_speed_radps: 20.0
      # dead (frozen) encoder: counter unchanged for frozen_cycles samples while the partner
      # joint (the other ankle of the same plane, coupled through the body) covered a range
      # of partner_motion_counts or more since the joint's last change (a +-1 dither covers
      # 1); 'none' = no partner, not checked
      partner_joints: [right_ankle_roll, left_ankle_roll, right_ankle_pitch, left_ankle_pitch,
                       none, none]
      frozen_cycles: 100
      partner_motion_counts: 50
      velocity_cutoff_hz: 50.0      # digital differentiating filter cut-off

    dac:
      full_scale_v: 10.0            # code -32768..32767 = -10..+10 V
      code_min: -32768
      code_max: 32767
      amplifier_gain_a_per_v: 0.3   # current-mode amplifier
      torque_constant_nm_per_a: 0.0234
      efficiency: [0.75, 0.75, 0.80, 0.80, 0.72, 0.72]
      torque_limit_nm: [2.5, 2.5, 1.2, 1.2, 4.0, 4.0]

    command_timeout_s: 0.005        # a command older than this -> zero torque + fault
    board_silent_cycles: 5          # a board unheard for more cycles -> fault, zero torque
    max_counter_gap: 6              # rolling counter may skip up to 5 lost frames (= board_silent_cycles)
    counter_conflict_rejects: 4     # counter rejects of one message in 4 distinct cycles ...
    counter_conflict_window_cycles: 16  # ... within 16 cycles: a second sender (fault)
    shutdown_zero_cycles: 10        # cycles of zero-torque frames (outputs disabled) delivered on shutdown
    shutdown_max_cycles: 200        # ... giving up (reported) if they cannot be sent by then
    reopen_backoff_initial_s: 0.01  # bus reopen back-off after a python-can error ...
    reopen_backoff_max_s: 1.0       # ... doubling up to this
    max_frames_per_cycle: 64        # receive at most this many frames per bus per cycle
