# Generated from config/scenarios/ur5_p3.yaml by
#   python -m adaptive_joint_ctrl.interface.params_files --write
# Do not edit: a test checks this file against the scenario.
/**/plant_sim:
  ros__parameters:
    joint_names:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    model: ur5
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
    payload_kg: 5.0
    gravity_scale: 1.0
    effort_limits:
    - 150.0
    - 150.0
    - 150.0
    - 28.0
    - 28.0
    - 28.0
    initial_positions:
    - 0.0
    - -1.5707963267948966
    - 0.0
    - -1.5707963267948966
    - 0.0
    - 0.0
    disturbances: '[]'
/**/reference_generator:
  ros__parameters:
    use_sim_time: true
    joints:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    source: cycloid
    control_period: 0.001
    duration: 5.0
    cycloid.period: 3.0
    cycloid.t0: 0.0
    cycloid.shoulder_pan_joint.start: 0.0
    cycloid.shoulder_pan_joint.goal: 1.5707963267948966
    cycloid.shoulder_lift_joint.start: -1.5707963267948966
    cycloid.shoulder_lift_joint.goal: -0.7853981633974483
    cycloid.elbow_joint.start: 0.0
    cycloid.elbow_joint.goal: 1.5707963267948966
    cycloid.wrist_1_joint.start: -1.5707963267948966
    cycloid.wrist_1_joint.goal: 0.0
    cycloid.wrist_2_joint.start: 0.0
    cycloid.wrist_2_joint.goal: 1.5707963267948966
    cycloid.wrist_3_joint.start: 0.0
    cycloid.wrist_3_joint.goal: 1.5707963267948966
/**/shoulder_pan_joint_controller:
  ros__parameters:
    joint: shoulder_pan_joint
    joint_names:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -6.28318530718
    limits.upper: 6.28318530718
    limits.velocity: 3.15
    p2: 8000.0
    p3: 800.0
    c0: 0.712
    c1: 0.712
    c2: 0.712
    c3: 0.0712
    k0: 0.00142
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.00142
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/shoulder_lift_joint_controller:
  ros__parameters:
    joint: shoulder_lift_joint
    joint_names:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -6.28318530718
    limits.upper: 6.28318530718
    limits.velocity: 3.15
    p2: 8000.0
    p3: 800.0
    c0: 6.16
    c1: 6.16
    c2: 6.16
    c3: 0.616
    k0: 0.0123
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.0123
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/elbow_joint_controller:
  ros__parameters:
    joint: elbow_joint
    joint_names:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -3.14159265359
    limits.upper: 3.14159265359
    limits.velocity: 3.15
    p2: 8000.0
    p3: 800.0
    c0: 1.59
    c1: 1.59
    c2: 1.59
    c3: 0.159
    k0: 0.00319
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.00319
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/wrist_1_joint_controller:
  ros__parameters:
    joint: wrist_1_joint
    joint_names:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -6.28318530718
    limits.upper: 6.28318530718
    limits.velocity: 3.2
    p2: 8000.0
    p3: 800.0
    c0: 0.288
    c1: 0.288
    c2: 0.288
    c3: 0.0288
    k0: 0.000576
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.000576
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/wrist_2_joint_controller:
  ros__parameters:
    joint: wrist_2_joint
    joint_names:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -6.28318530718
    limits.upper: 6.28318530718
    limits.velocity: 3.2
    p2: 8000.0
    p3: 800.0
    c0: 0.289
    c1: 0.289
    c2: 0.289
    c3: 0.0289
    k0: 0.000578
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.000578
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
/**/wrist_3_joint_controller:
  ros__parameters:
    joint: wrist_3_joint
    joint_names:
    - shoulder_pan_joint
    - shoulder_lift_joint
    - elbow_joint
    - wrist_1_joint
    - wrist_2_joint
    - wrist_3_joint
    controller_type: thesis_adaptive
    control_period: 0.001
    autostart: true
    limits.lower: -6.28318530718
    limits.upper: 6.28318530718
    limits.velocity: 3.2
    p2: 8000.0
    p3: 800.0
    c0: 0.0874
    c1: 0.0874
    c2: 0.0874
    c3: 0.00874
    k0: 0.000175
    f1.kind: constant
    f1.value: 0.0
    f2.kind: constant
    f2.value: 0.0
    f3.kind: constant
    f3.value: 0.000175
    accelerator_ki: true
    accelerator_kf: true
    integration: euler_forward
    effort_limit: 0.0
    inertia_estimate.constant: 0.0
    inertia_estimate.cos_coefficient: 0.0
    inertia_estimate.coupled_joint: ''
