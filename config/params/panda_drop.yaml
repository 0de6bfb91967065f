# Generated from config/scenarios/panda_drop.yaml by
#   python -m adaptive_joint_ctrl.interface.params_files --write
# Do not edit: a test checks this file against the scenario.
/**/plant_sim:
  ros__parameters:
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    model: panda
    payload_offset:
    - 0.0
    - 0.0
    - 0.0
    friction: true
    timing_mode: lockstep
    interface: per_joint
    control_period: 0.001
    plant_substeps: 4
    duration: 5.0
    miss_rate: 0.0
    miss_seed: 0
    miss_burst: 0.0
    payload_kg: 3.0
    gravity_scale: 1.0
    effort_limits:
    - 87.0
    - 87.0
    - 87.0
    - 87.0
    - 12.0
    - 12.0
    - 12.0
    initial_positions:
    - 0.0
    - -0.7853981633974483
    - 0.0
    - -2.356194490192345
    - 0.0
    - 1.5707963267948966
    - 0.7853981633974483
    disturbances: '[{"type": "random_torque", "t_start_s": 0.9, "t_end_s": 1.6, "amplitude": 2.0, "distribution":
      "uniform", "hold_s": 0.01, "seed": 4}, {"type": "payload_change", "t_s": 1.5, "payload_kg": 0.0}]'
/**/reference_generator:
  ros__parameters:
    use_sim_time: true
    joints:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    source: cycloid
    control_period: 0.001
    duration: 5.0
    cycloid.period: 3.0
    cycloid.t0: 0.0
    cycloid.panda_joint1.start: 0.0
    cycloid.panda_joint1.goal: 1.5707963267948966
    cycloid.panda_joint2.start: -0.7853981633974483
    cycloid.panda_joint2.goal: 0.0
    cycloid.panda_joint3.start: 0.0
    cycloid.panda_joint3.goal: 1.5707963267948966
    cycloid.panda_joint4.start: -2.356194490192345
    cycloid.panda_joint4.goal: -0.7853981633974483
    cycloid.panda_joint5.start: 0.0
    cycloid.panda_joint5.goal: 1.5707963267948966
    cycloid.panda_joint6.start: 1.5707963267948966
    cycloid.panda_joint6.goal: 3.141592653589793
    cycloid.panda_joint7.start: 0.7853981633974483
    cycloid.panda_joint7.goal: 2.356194490192345
/**/panda_joint1_controller:
  ros__parameters:
    joint: panda_joint1
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -2.8973
    limits.upper: 2.8973
    limits.velocity: 2.175
    p2: 8000.0
    p3: 800.0
    c0: 0.681
    c1: 0.681
    c2: 0.681
    c3: 0.0681
    k0: 0.00136
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.00136
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/panda_joint2_controller:
  ros__parameters:
    joint: panda_joint2
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -1.7628
    limits.upper: 1.7628
    limits.velocity: 2.175
    p2: 8000.0
    p3: 800.0
    c0: 1.5
    c1: 1.5
    c2: 1.5
    c3: 0.15
    k0: 0.00299
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.00299
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/panda_joint3_controller:
  ros__parameters:
    joint: panda_joint3
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -2.8973
    limits.upper: 2.8973
    limits.velocity: 2.175
    p2: 8000.0
    p3: 800.0
    c0: 1.05
    c1: 1.05
    c2: 1.05
    c3: 0.105
    k0: 0.00209
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.00209
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/panda_joint4_controller:
  ros__parameters:
    joint: panda_joint4
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -3.0718
    limits.upper: -0.0698
    limits.velocity: 2.175
    p2: 8000.0
    p3: 800.0
    c0: 1.32
    c1: 1.32
    c2: 1.32
    c3: 0.132
    k0: 0.00265
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.00265
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/panda_joint5_controller:
  ros__parameters:
    joint: panda_joint5
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -2.8973
    limits.upper: 2.8973
    limits.velocity: 2.61
    p2: 8000.0
    p3: 800.0
    c0: 0.206
    c1: 0.206
    c2: 0.206
    c3: 0.0206
    k0: 0.000412
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.000412
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/panda_joint6_controller:
  ros__parameters:
    joint: panda_joint6
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -0.0175
    limits.upper: 3.7525
    limits.velocity: 2.61
    p2: 8000.0
    p3: 800.0
    c0: 0.231
    c1: 0.231
    c2: 0.231
    c3: 0.0231
    k0: 0.000463
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.000463
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/panda_joint7_controller:
  ros__parameters:
    joint: panda_joint7
    joint_names:
    - panda_joint1
    - panda_joint2
    - panda_joint3
    - panda_joint4
    - panda_joint5
    - panda_joint6
    - panda_joint7
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -2.8973
    limits.upper: 2.8973
    limits.velocity: 2.61
    p2: 8000.0
    p3: 800.0
    c0: 0.0796
    c1: 0.0796
    c2: 0.0796
    c3: 0.00796
    k0: 0.000159
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.000159
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
