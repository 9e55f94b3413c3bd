# Universal Robots UR5e (6 DOF, MuJoCo model anat_control/arms/models/ur5e.xml): everything
# the three nodes need for this arm (ros__parameters, as for `ros2 run ... --params-file`).
# Parameters: docs/parameters.md. `bringup --arm ur5e` uses this file.
#
# The plant parameters marked "preset" in docs/parameters.md come from `scenario` unless
# given here; this file gives only what the arm needs of its own: its pose (the presets'
# poses are ANAT-3's), and no eq. (31) disturbance (it was sized for ANAT-3: on the UR5e's
# last wrist link it alone gives errors of the order of a radian). `scenario: robust` adds
# the robust payload, friction, noise and jitter; the disturbance stays off unless
# disturbance_scale is set here or on the command line.
plant:
  ros__parameters:
    scenario: paper
    arm: ur5e
    joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
             wrist_2_joint, wrist_3_joint]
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
    disturbance_scale: 0.0     # no eq. (31) disturbance on a real arm (see above)
    inner_step_s: 0.001        # MuJoCo physics step (s), the model's own timestep
    # The reference's offset plus an initial error like the paper's (0.1 rad): elbow bent,
    # wrist 2 at -90 deg (away from the elbow, wrist and shoulder singularities).
    initial_positions: [0.1, -1.3, 1.5, -1.87, -1.47, -0.1]

anat_controller:
  ros__parameters:
    joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
             wrist_2_joint, wrist_3_joint]
    law: ntsosm
    # Tuned in simulation (bench/study_tuning.py, docs/tuning.md): the paper's gains, and
    # M̄ = 0.3 diag(M(q)) at the reference's offset (2 significant digits). The TDE gains,
    # the eigenvalues of M(q)⁻¹M̄, then lie in [0.15, 1.01] along the reference, inside the
    # band [0.063, 1.70] that the sampled loop of each TDE mode needs at 100 Hz with these
    # gains. The paper's rule max_q ‖I − M(q)⁻¹M̄‖₂ is 0.98 along the reference and
    # 2.3 over the whole joint range (docs/tuning.md: neither is what decides).
    m_bar: [0.59, 0.91, 0.3, 0.037, 0.032, 0.03]
    lambda1: 5.0
    lambda2: 2.0
    lambda3: 30.0
    switching_gain: 2.0
    # Bound on the terminal term's local gain λ2 e^(−βt) ρ^(−α) (1/s), so that NTSOSM-TDE holds
    # still at zero error: half the bound 31/s that the sampled loop takes with this
    # M̄ at 100 Hz (docs/hold.md, laws.ntsosm.terminal_gain_bound).
    terminal_gain_limit: 15.0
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
    effort_limits: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]   # N·m (UR5e data sheet)
    # Joint ranges (rad) of the model file (UR5e data sheet): trajectory points outside are
    # refused.
    position_min: [-6.28318531, -6.28318531, -3.14159265, -6.28318531, -6.28318531, -6.28318531]
    position_max: [6.28318531, 6.28318531, 3.14159265, 6.28318531, 6.28318531, 6.28318531]
    # q_d = offset + A sin(ωt) around a pose away from joint limits and singularities.
    reference: sinusoid
    reference_offset: [0.0, -1.2, 1.4, -1.77, -1.57, 0.0]
    reference_amplitude: [0.4, 0.3, 0.3, 0.3, 0.3, 0.3]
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
