# WMDS profile: The study's multi-body simulation (method.md §5).
# A ROS 2 parameter file: `--ros-args --params-file config/mbs_study.yaml`.
# '/**' holds the facts every node shares; each node has its own section.
# SI units; angles in rad (degrees in comments only).
/**:
  ros__parameters:
    # --- scheduling (wmds_common.realtime): SCHED_FIFO priority of each node's process,
    # 0 = normal; the control chain and the recorder 30, the bus nodes 35, the watchdog 40 ---
    sched_priority: 30
    # --- heartbeats (wmds_common.node): smallest interval between two /wmds/heartbeat
    # messages of a node; the watchdog's heartbeat_timeout must exceed it by two of its
    # loops. 20 ms: a beat costs each receiver ~0.2 ms of CPU on the CI VM (README) ---
    heartbeat_period: 0.02        # [s]
    # --- base (method.md §5) ---
    mass: 1200.0                 # m [kg]
    cg_height: 0.48            # h_CG [m]
    triangle_edge: 2.54        # l_t [m]
    yaw_inertia: 945.0         # Θ_zz,DS [kg m²]
    steer_inertia: 1.09       # Θ_steer [kg m²]
    wheel_radius: 0.15       # r_w [m]
    gear_ratio: 5.0          # Neugart PLFN 140
    wheel_torque_max: 1200.0 # 240 N m motor peak × 5 [N m]
    steer_torque_max: 1200.0 # [N m]
    mu_max: 1.0              # friction demand limit; rollover check uses it
    # --- CAN bus (python-can) ---
    can_interface: wmds_multicast  # socketcan on the prototype (simulated bus: wmds_common.multicast_can)
    can_channel: 239.74.163.2      # can0 on the prototype
    can_bitrate: 500000
    # --- BAMOCAR-D3 inverters (bamocar.md): traction 1-3, steer 1-3 ---
    inverter_rx_ids: [513, 514, 515, 529, 530, 531]   # 0x201-0x203, 0x211-0x213
    inverter_tx_ids: [385, 386, 387, 401, 402, 403]   # 0x181-0x183, 0x191-0x193
    torque_full_scale: 1200.0        # wheel torque at digit 32767 [N m]
    steer_torque_full_scale: 1200.0  # steer torque at digit 32767 [N m]
    speed_max_rpm: 6500.0            # N_max, register 0xC8 [rpm]
    position_counts_per_rev: 65536
    inverter_can_timeout_ms: 50      # register 0xD0 [ms]
    # --- clamp relay module (bamocar.md) ---
    relay_keepalive_id: 240    # 0x0F0
    relay_status_id: 241       # 0x0F1
    relay_timeout_ms: 50.0
    relay_rearm_frames: 10
    relay_keepalive_period_ms: 20.0
    brake_reset_delay: 0.5       # lifting brake: relay closed at rest -> the wheels carry the base again [s] (plant; wmds run waits for it)
    # --- the hall and the lifting brake (the watchdog's geofence, the mca's MPC) ---
    # Permitted workspace: simple polygon x1, y1, x2, y2, ... in the odom frame [m]
    # (origin = start position of the base). A 200 m x 200 m test track around the
    # start, large enough for the 8-track (12.2 m/s, R = 25 m) wherever it heads;
    # set the real hall's outline (less its run-off area) here or with --param.
    workspace_polygon: [-100.0, -100.0, 100.0, -100.0, 100.0, 100.0, -100.0, 100.0]
    stop_deceleration: 6.5      # a_stop [m/s²]: ~7 measured (method.md §6), below mu_min·g = 6.9
    detection_latency: 0.1      # at full speed until the pads brake: odom, loop, relay, pad drop [s]
    geofence_margin: 0.5        # the braking path keeps this from the boundary [m]

# Node sections follow (each package owns its node's section).

recorder:
  ros__parameters:
    sched_priority: 30        # SCHED_FIFO (see /**)
    path: ''                  # '' = out/session-<UTC time>.mcap; `wmds run --record` sets it
    discovery_period: 0.5     # graph scan for new topics [s]
    poll_period: 0.02         # waiting messages taken from the subscriptions, and its heartbeat [s]
    flush_period: 1.0         # a crash loses at most about this much [s]
    chunk_size: 262144        # chunk closed early at this size [B]
    compression: zstd         # zstd, lz4 or none
    queue_size: 50000         # messages waiting for the writer thread, then dropped
    qos_depth: 1000           # history depth of each subscription
    fsync: true               # every flush put on the disk (survives a power loss)
    live_port: 8765           # live view (Foxglove WebSocket), `wmds run --live`; 0 = off
    live_address: 127.0.0.1   # 127.0.0.1 = this machine only; 0.0.0.0 = every interface

watchdog:
  ros__parameters:
    sched_priority: 40        # SCHED_FIFO (see /**)
    # workspace_polygon, stop_deceleration, detection_latency, geofence_margin: in /**
    # (the hall and the lifting brake; the mca's MPC keeps the base inside the same fence)
    max_speed: 15.0             # [m/s]; the 8-track runs at 12.2 m/s
    heartbeat_timeout: 0.05     # [s] (interfaces.md default 50 ms)
    expected_nodes: [vehicle_input, mca, motion_control, can_bridge, plant, recorder]
    odom_timeout: 0.1           # [s]
    drive_status_timeout: 0.5   # [s]
    expected_inverters: 6
    standstill_speed: 0.05      # [m/s]
    standstill_yaw_rate: 0.05   # [rad/s]
    relay_status_timeout: 0.1   # relay module status every 20 ms [s]
    relay_feedback_grace: 0.4   # > 10 re-arm frames x 20 ms + relay_status_timeout [s]
    loop_period: 0.01           # working loop [s]
    loop_overrun: 0.03          # keep-alive gap 20 - 5 + 30 + 5 ms margin <= relay_timeout_ms [s]
    relay_driver: can_keepalive # can_keepalive, gpio or none

motion_control:
  ros__parameters:
    # Control set-up (method.md §3): kinOLC, kinCLC, dynOLC, dynCLC.
    # Changes at run time only while /safety/stop is true.
    setup: dynCLC
    cornering_stiffness: 67000.0          # c_α of the linear tire model [N/rad]: the MBS study tire: 67 kN/rad at 4 kN
    # PI on the accelerations (8-track values of the study: KP = 0, KI = 5 1/s)
    pi_kp_translation: 0.0                # [-]
    pi_ki_translation: 5.0                # [1/s]
    pi_kp_yaw: 0.0                        # [-]
    pi_ki_yaw: 5.0                        # [1/s]
    pi_integrator_limit_translation: 2.0  # anti-windup clamp [m/s²]
    pi_integrator_limit_yaw: 2.0          # anti-windup clamp [rad/s²]
    yaw_accel_filter_time_constant: 0.02  # filtered differentiator of the yaw rate [s]
    desired_state_time_constant: 2.0      # pull of the integrated desired state to the measured [s]
    standstill_speed: 0.1                 # below: orient the wheel along its force [m/s]
    standstill_blend: 0.1                 # above, over this band: blend to the travel direction [m/s]
    standstill_force: 50.0                # standing: from it follow the force fully, below partly [N]
    steer_rate_max: 20.0                  # steer-rate limit [rad/s] (90° in 0.1 s needs 15.7 mean)
    min_wheel_load_fraction: 0.05         # wheel-lift limiting target, fraction of m·g/3 [-]
    state_timeout: 0.05                   # /wmds/odom, /wmds/imu older: zero torque, ERROR [s]
    max_step: 0.1                         # longer gap between demands: restart [s]
    # Power model (method.md §4)
    drive_efficiency: 0.8                 # η [-]
    recuperation_power_min: -29000.0      # P_min, maximum recuperation [W]

vehicle_input:
  ros__parameters:
    # t_junction, t_junction_6, eight_track, eight_track_slow, urban, csv:PATH, mcap:PATH
    maneuver: t_junction
    rate: 200.0                 # /vehicle/imu rate [Hz]
    autostart: true             # start once /vehicle/imu has a subscriber (false: ~/start)
    seed: 1                     # seed of the synthetic urban drive

mca:
  ros__parameters:
    # Ideal MCA (method.md §2). The T-junctions and the urban drive run with the study's
    # tuning (method.md §2.1) when `wmds run` / `wmds analyze` start them; these values
    # serve every other input: d = 1.49, T = 1.6 s, the urban drive's first set.
    scaling: 1.0                # k [-]
    yaw_scaling: 1.0            # [-]
    lp_damping: 1.49            # d [-]
    lp_time_constant: 1.6       # T [s]
    tau_v: 4.49                 # washout velocity time constant [s]
    tau_d: 19.77                # washout displacement time constant [s]
    stability_margin_c: 0.5     # tau_d·tau_v > 4 T²/c [4]: accepts every set of the study
    tilt_rate_limit: 0.10472    # 6 °/s [rad/s]; |d a_tilt/dt| <= g · limit
    tilt_max_accel: 3.92266     # 0.4 g, about 24° of tilt [m/s²]
    bypass: false               # true: no tilt, no washout (8-track, motion control alone)
    tilt_accel_limiter: false   # optional second-order limiter (changes the cue)
    tilt_accel_limit: 0.10472   # 6 °/s² [rad/s²], used by the optional limiter only
    tilt_convention: cabin_attitude   # /mca/tilt as ISO 8855 cabin roll/pitch; or method_formula
    input_rate: 200.0           # nominal /vehicle/imu rate; the low-pass is discretised for it [Hz]
    input_max_age: 0.1          # older /vehicle/imu stamps are dropped [s]
    input_accel_max: 30.0       # larger |a_x| or |a_y| is dropped [m/s²]
    input_yaw_rate_max: 3.0     # larger |yaw rate| is dropped [rad/s]
    odom_timeout: 0.1           # no /wmds/odom for longer: ERROR, the washout cannot work [s]
    # --- algorithm: ideal (method.md §2) or mpc (workspace-aware, wmds_mca.core.mpc; the
    # hall and the brake from /**). Weights and limits of the MPC (README "MPC") ---
    algorithm: ideal
    mpc_rate: 12.5              # QP solves per second; the first step is played out between [Hz]
    mpc_horizon: 16             # prediction steps [-]
    mpc_step: 0.18              # the second step; each later one mpc_step_growth longer [s]
    mpc_step_growth: 1.1        # move blocking: horizon 0.08 + 0.18·(1.1^15 - 1)/0.1 = 5.8 s [-]
    mpc_reference_decay: 1.0    # the newest scaled input decays over the horizon (causal) [s]
    mpc_weight_force: 1.0       # perceived specific force error
    mpc_weight_accel: 0.005     # base acceleration (the tilt is preferred)
    mpc_weight_tilt_rate: 0.3   # tilt rate
    mpc_weight_tilt_rate_base: 1.0  # tilt rate seen from the base (E rate - yaw x tilt)
    mpc_weight_position: 0.004  # washout to the hall's centre
    mpc_weight_velocity: 0.02   # washout to rest
    mpc_weight_tilt: 0.002      # tilt back to level
    mpc_weight_jerk: 0.002      # change of the base acceleration
    mpc_tilt_rate_limit: 0.099  # |tilt rate| <= g · limit, below the perception threshold [rad/s]
    mpc_tilt_accel_limit: 0.099 # |tilt acceleration| <= g · limit, below the threshold [rad/s²]
    accel_max: 6.0              # friction-limited base acceleration [m/s²]
    base_speed_max: 12.0        # base speed limit, below the watchdog's max_speed [m/s]
    hall_margin: 0.5            # braking path kept this far inside the geofence [m]
    mpc_degraded_timeout: 1.0   # fallback or slack this long in a row: ERROR, the watchdog trips [s]

plant:
  ros__parameters:
    sched_priority: 35        # SCHED_FIFO (see /**)
    # simulated plant (wmds_sim, src/wmds_sim/README.md); the vehicle, CAN, inverter
    # and relay values come from the '/**' section above
    tire_set: pneumatic           # the study's MF 5.2 tire, 67 kN/rad at 4 kN
    tire_friction_scale: 1.0      # road surface: scales the tire's peak friction [-]
    wheel_inertia: 1.1            # wheel + motor rotor through the gearbox (5²) [kg m²]
    torque_time_constant: 0.001   # motor torque lag, closed current loop [s]
    steer_mode: position          # steer drives: 0x6E with their own position loop
    steer_bandwidth: 120.0        # position loop gain = small-signal bandwidth [1/s]
    steer_speed_gain: 400.0       # speed loop gain [1/s]
    release_delay: 0.02           # relay open -> clamps let go: the magnets' decay, assumption [s]
    pad_friction: 0.7             # μ_pad (method.md §6: 0.7-1.0) [-]
    # the drop of the pads (src/wmds_sim/README.md, 'The drop of the pads')
    pad_units: 6                  # lifting units, two per edge (method.md §6) [-]
    pad_stroke: 0.039             # pad stroke 39 mm (method.md §6) [m]
    pad_clearance: 0.01           # ground clearance in operation 10 mm (method.md §6) [m]
    pad_load_max: 8688.0          # maximum pad load (method.md §6) [N]
    lever_force_start: 4000.0     # knee-lever force at the pad, stroke start: assumption [N]
    lever_force_end: 2500.0       # ... at the stroke end, where it locks: assumption [N]
    pad_mass: 1.5                 # moving mass of one pad unit: assumption [kg]
    pad_stiffness: 1000000.0      # pad-ground contact stiffness: assumption [N/m]
    pad_damping: 3000.0           # pad-ground contact damping: assumption [N s/m]
    wheel_stiffness: 200000.0     # tyre vertical stiffness, the study's tire (method.md §5) [N/m]
    wheel_damping: 50.0           # tyre vertical damping, the study's tire (method.md §5) [N s/m]
    start_on_pads: true           # power-up with the relay open: the base sits on its pads
    bus_voltage: 532.8            # DC bus, 144 Li-Po cells nominal [V]
    boot_can_timeout_ms: 65535    # 0xD0 before the bridge writes it: off
    sensor_rate: 200.0            # /wmds/odom and /wmds/imu [Hz]
    sensor_delay: 0.0             # measurement delay [s]
    accel_noise_std: 0.0          # [m/s²]
    gyro_noise_std: 0.0           # [rad/s]
    step_timer_rate: 200.0        # timer running the 1 ms steps [Hz]

can_bridge:
  ros__parameters:
    sched_priority: 35        # SCHED_FIFO (see /**)
    # BAMOCAR-D3 bridge (src/wmds_drive_can/README.md); ids, scalings in '/**'
    min_rate: 100.0                # setpoints repeated at least this often (gap timer) [Hz]
    cmd_timeout: 0.05              # wheel_cmd older (from its stamp): zero torque, ERROR [s]
    reply_timeout: 0.05            # inverter silent longer: ERROR [s]
    startup_grace: 1.0             # first reply may take this long (WARN meanwhile) [s]
    steer_mode: position           # position (0x6E, drive's loop) or torque (bridge's loop)
    steer_kp: 15000.0              # torque mode: [N m/rad]
    steer_kd: 300.0                # torque mode: [N m s/rad]
    config_write_interval: 0.01    # pause between configuration writes [s]
    enable_reply_timeout: 0.2      # wait for the 0xE2 / 0xE8 reads [s]
    enable_confirm_timeout: 0.3    # wait for status bit 0 after the enable [s]
    enable_retry_interval: 2.0     # after a failed enable sequence [s]
    # cyclic feedback (at most 8): speed, position, torque, current, status, errors,
    # bus voltage, motor temperature. Speed, position and torque every 20 ms (the
    # loops and /drive/joint_states); status and errors every 50 ms: an inverter that
    # faults drops its power stage itself, the watchdog hears of it within 50 ms plus
    # a loop (1650 -> 1290 replies/s on the bus, each a receive in the bridge)
    feedback_registers: [48, 109, 160, 32, 64, 143, 235, 73]
    feedback_periods_ms: [20, 20, 20, 100, 50, 50, 100, 200]
    poll_registers: [74, 75]       # IGBT, air temperature: read once every poll_period
    poll_period: 0.5               # [s]
    inverter_signs: [1, 1, 1, 1, 1, 1]
    steer_angle_offsets: [0.0, 0.0, 0.0]   # steer angle at count 0 [rad]
    status_rate: 10.0              # /drive/status, and at once on a change [Hz]
    joint_state_rate: 50.0         # /drive/joint_states, at most: the feedback's 20 ms cyclic period [Hz]
    latency_window: 2000           # commands in the latency percentiles [-]
    bus_retry_min: 0.01            # back-off after a send failure [s]
    bus_retry_max: 1.0             # [s]
