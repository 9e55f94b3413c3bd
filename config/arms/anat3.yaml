# ANAT-3, the paper's 3-joint arm (closed-form stand-in): the parameters of the three nodes
# (ros__parameters, as for `ros2 run ... --params-file`). Defaults are the paper's
# (Section 4.3). Every parameter is described in docs/parameters.md; every value is
# validated at start, and the controller's gains may be changed at run time.
# config/anat.yaml is this file (a link), under its old name.
#
# Scenario presets and this file: the plant parameters marked "preset" in
# docs/parameters.md (rate, disturbance, payload, friction, noise, jitter, seed, initial
# state, integration step) are left out here, so that they come from `scenario`
# (`bringup --scenario robust` then really runs with the robust perturbations). Uncomment
# one to override the preset, whatever the scenario.
plant:
  ros__parameters:
    scenario: paper            # paper, robust, quintic or fast (see docs/offline.md)
    arm: anat3
    joints: [joint1, joint2, joint3]
    publish_order: [""]        # [""] = order of joints; may reorder / add extra joints
    clock: realtime            # realtime (wall timer) or lockstep (publishes /clock)
    command_timeout_s: 0.5     # on_command_timeout when commands stop; 0 = off
    on_command_timeout: zero_torque  # or brake: held where it is until the next command
    command_max_age_s: 0.1     # real time: a command older than this is refused (a late one)
    diagnostics_period_s: 1.0  # /diagnostics; 0 = off
    duration_s: 0.0            # stop after this much plant time; 0 = until stopped
    start_on_first_command: true
    actuation_delay_samples: 0  # lockstep only: commands act this many samples late
    qos_reliability: reliable
    start_subscribers: 1       # publish nothing until joint_states has this many subscribers
    start_clock_subscribers: 0 # lockstep: and until /clock has this many
    strict_parameters: false   # true: refuse a parameter the node does not know
    # Preset-driven (values of the paper preset shown):
    # rate_hz: 100.0
    # disturbance_scale: 1.0     # eq. (31)
    # payload_mass: 0.0
    # viscous_friction: [0.0, 0.0, 0.0]
    # coulomb_friction: [0.0, 0.0, 0.0]
    # noise_q_std: 0.0
    # noise_dq_std: 0.0
    # jitter_std: 0.0
    # inner_step_s: 0.0005
    # initial_positions: [0.15, -0.1, 0.1]
    # initial_velocities: [0.0, 0.0, 0.0]
    # seed: 0

anat_controller:
  ros__parameters:
    joints: [joint1, joint2, joint3]
    law: ntsosm                # ntsosm, smc or tdc
    lambda1: [5.0, 5.0, 5.0]   # per-joint values: one number (every joint) or one per joint
    lambda2: [2.0, 2.0, 2.0]
    lambda3: [30.0, 30.0, 30.0]
    switching_gain: [2.0, 2.0, 2.0]
    m_bar: [0.15, 0.15, 0.15]
    alpha: 0.25
    beta: 0.4
    smc_lambda: [5.0, 5.0, 5.0]
    smc_switching_gain: [2.0, 2.0, 2.0]
    tdc_kp: [25.0, 25.0, 25.0]
    tdc_kd: [10.0, 10.0, 10.0]
    effort_limits: [10.0, 25.0, 10.0]   # N·m per joint, 0 = no limit (assumed: docs/arms.md)
    position_min: [0.0, 0.0, 0.0]    # trajectory points outside [min, max] are refused;
    position_max: [0.0, 0.0, 0.0]    # 0 and 0 = no limits (the closed-form model has none)
    tau_init: [0.0, 0.0, 0.0]
    lowpass_gamma: 0.0
    accel_estimate: velocity
    integration_constant: zero_s0
    rho_min: 1.0e-12
    reference: sinusoid        # hold (the default), trajectory, sinusoid or quintic
    reference_amplitude: [0.5, 0.4, 0.3]
    reference_omega: 1.0
    reference_offset: [0.0, 0.0, 0.0]
    move_start: [0.0, 0.0, 0.0]
    move_goal: [0.5, 0.4, 0.3]
    move_duration: 4.0
    move_t_start: 1.0
    state_timeout_s: 0.5        # this VM stalls 20-300 ms at times: 0.1 s trips on them
    on_state_timeout: zero     # zero: one zero command on timeout; silent: none
    max_state_age_s: 0.1       # a state older than this is refused; 0 = no limit
    resume_after_stop: hold    # after a stop: hold the measured pose (or reference)
    lockstep: false            # true with a lockstep plant (bringup --lockstep sets it)
    autostart: false           # a managed node: bringup (or the lifecycle services) activates it
    diagnostics_period_s: 1.0  # /diagnostics; 0 = off
    state_qos: best_effort     # matches reliable and best-effort publishers
    profile_output: ""
    strict_parameters: false   # true: refuse a parameter the node does not know

recorder:
  ros__parameters:
    topics: [/joint_states, /effort_controller/commands, /clock, /anat_controller/reference,
             /anat_controller/signals, /anat_controller/settings,
             /anat_controller/trajectory_status, /diagnostics]
