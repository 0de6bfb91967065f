# Variant of ch5_est_p1 (figure 5.1) with a 0.5 ms control period: stable under every
# integration rule, where the thesis case at 1 ms sits at the edge of sampled-data stability.
name: ch5_est_p1_dt05ms
description: >
  Variant of ch5_est_p1 (figure 5.1) with a 0.5 ms control period: stable under every
  integration rule, where the thesis case at 1 ms sits at the edge of sampled-data
  stability.
plant:
  model: puma560_2link
  joint_names: [shoulder, elbow]
  payload_kg: 10.0
  gravity_scale: 1.0
reference:
  type: cycloid
  period_s: 1.0
  joints:
    shoulder: {start_rad: -1.5707963267948966, goal_rad: 0.0}
    elbow: {start_rad: 0.0, goal_rad: 1.5707963267948966}
controller:
  type: thesis_adaptive
  joints:
    # Section 5.1 values; every term scaled by the estimated inertia of eq. 5.1 with the
    # nominal 10 kg payload and l = 0.432 m:
    #   m11_hat = a1 + a2 cos q2 + 2 m_l l^2 (1 + cos q2) = 7.55248 + 5.85248 cos q2
    #   m22_hat = a3 + m_l l^2 = 2.57624
    # The shoulder's estimate needs the elbow's angle: this joint is coupled.
    shoulder:
      {p2: 8000.0, p3: 800.0, c0: 1.0, c1: 1.0, c2: 1.0, c3: 0.1, k0: 0.002,
       f3: {kind: constant, value: 0.002},
       inertia_estimate: {constant: 7.55248, cos_coefficient: 5.85248, coupled_joint: elbow}}
    elbow:
      {p2: 8000.0, p3: 800.0, c0: 4.0, c1: 4.0, c2: 4.0, c3: 0.4, k0: 0.002,
       f3: {kind: constant, value: 0.002},
       inertia_estimate: {constant: 2.57624}}
disturbances: []
timing:
  control_period_s: 0.0005
  plant_substeps: 4
  duration_s: 3.0
