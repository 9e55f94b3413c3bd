# Franka Emika Panda (7 DOF, MuJoCo model anat_control/arms/models/panda.xml, dynamic
# parameters of Gaz et al., RA-L 2019): everything the three nodes need for this arm
# (ros__parameters, as for `ros2 run ... --params-file`). Parameters: docs/parameters.md.
# `bringup --arm panda` uses this file.
#
# The plant parameters marked "preset" in docs/parameters.md come from `scenario` unless
# given here; this file gives only what the arm needs of its own: its pose (the presets'
# poses are ANAT-3's; q = 0 is outside joint 4's range), and no eq. (31) disturbance (sized
# for ANAT-3). `scenario: robust` adds the robust payload, friction, noise and jitter.
plant:
  ros__parameters:
    scenario: paper
    arm: panda
    joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
             panda_joint6, panda_joint7]
    publish_order: [""]
    clock: realtime
    command_timeout_s: 0.5
    on_command_timeout: zero_torque
    command_max_age_s: 0.1     # real time: a command older than this is refused (a late one)
    diagnostics_period_s: 1.0  # /diagnostics; 0 = off
    duration_s: 0.0
    start_on_first_command: true
    actuation_delay_samples: 0  # lockstep only: commands act this many samples late
    qos_reliability: reliable
    start_subscribers: 1
    start_clock_subscribers: 0
    strict_parameters: false   # true: refuse a parameter the node does not know
    disturbance_scale: 0.0     # no eq. (31) disturbance on a real arm
    inner_step_s: 0.001        # MuJoCo physics step (s), the model's own timestep
    # The reference's offset (Franka's "ready" pose) plus an initial error of 0.1 rad.
    initial_positions: [0.1, -0.885, 0.1, -2.456, 0.1, 1.471, 0.885]

anat_controller:
  ros__parameters:
    joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
             panda_joint6, panda_joint7]
    law: ntsosm
    # Tuned in simulation (bench/study_tuning.py, docs/tuning.md): the paper's gains, and
    # M̄ = 0.3 diag(M(q)) at the reference's offset (2 significant digits). The TDE gains,
    # the eigenvalues of M(q)⁻¹M̄, then lie in [0.12, 1.07] along the reference, inside the
    # band [0.063, 1.70] that the sampled loop of each TDE mode needs at 100 Hz with these
    # gains. The paper's rule max_q ‖I − M(q)⁻¹M̄‖₂ is 0.92 along the reference and
    # 1.33 over the whole joint range (docs/tuning.md: neither is what decides).
    m_bar: [0.17, 0.46, 0.29, 0.27, 0.038, 0.04, 0.031]
    lambda1: 5.0
    lambda2: 2.0
    lambda3: 30.0
    switching_gain: 2.0
    # Bound on the terminal term's local gain λ2 e^(−βt) ρ^(−α) (1/s), so that NTSOSM-TDE holds
    # still at zero error: half the bound 17/s that the sampled loop takes with this
    # M̄ at 100 Hz (docs/hold.md, laws.ntsosm.terminal_gain_bound).
    terminal_gain_limit: 8.0
    # On an arm that is not this model, with a driver that is late (docs/mismatch.md): the
    # TDE takes the effort the driver reports (the torque that acted, not the one sent), the
    # law answers the state carried one sample ahead, the delay is estimated from that
    # effort (0 on the package's plant), and the supervisor lowers a joint's M̄ where the
    # loop leaves its band (the soft start from 1 % of M̄ at 1 kHz; none at 100 Hz). A driver
    # that reports no effort or not the torque it applied: tde_torque delayed, with
    # command_delay_samples its delay (docs/mismatch.md §2). The paper's law: the four
    # options commanded / 0 / false / none and supervisor off.
    tde_torque: measured
    command_delay_samples: 1
    estimate_delay: true
    delay_compensation: predict
    supervisor: adapt
    supervisor_start_scale: 0.01
    supervisor_ramp_s: 1.0
    smc_lambda: 5.0
    smc_switching_gain: 2.0
    tdc_kp: 25.0
    tdc_kd: 10.0
    effort_limits: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]   # N·m (Franka data sheet)
    # Joint ranges (rad) of the model file (Franka data sheet): trajectory points outside are
    # refused.
    position_min: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
    position_max: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
    # q_d = offset + A sin(ωt) around the "ready" pose, inside every joint's range.
    reference: sinusoid
    reference_offset: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    reference_amplitude: 0.3
    reference_omega: 1.0
    state_timeout_s: 0.5
    on_state_timeout: zero
    max_state_age_s: 0.1       # a state older than this is refused; 0 = no limit
    resume_after_stop: hold    # after a stop: hold the measured pose (or reference)
    lockstep: false            # true with a lockstep plant (bringup --lockstep sets it)
    autostart: false           # a managed node: bringup (or the lifecycle services) activates it
    diagnostics_period_s: 1.0  # /diagnostics; 0 = off
    state_qos: best_effort
    profile_output: ""
    strict_parameters: false   # true: refuse a parameter the node does not know

recorder:
  ros__parameters:
    topics: [/joint_states, /effort_controller/commands, /clock, /anat_controller/reference,
             /anat_controller/signals, /anat_controller/settings,
             /anat_controller/trajectory_status, /diagnostics]
