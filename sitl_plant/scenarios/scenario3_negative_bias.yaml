name: scenario3_negative_bias
description: >-
  What-if for the unsigned "10 % bias" of the paper: scenario 3 with the bias NEGATIVE (-0.10 of C_R,
  motors under-speed). The params report shows a negative hover margin from 60 s: not flyable.
duration_s: 95
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
payload:
  liquid_kg: 8.0
  spray_rate_kg_s: 0.04
  tank: {lx_m: 0.25, ly_m: 0.25, offset_frd_m: [0, 0, 0.15], damping_ratio: 0.05}
faults:
  - {t: 35, motors: [2, 3], kind: gain, magnitude: 0.8}
  - {t: 60, motors: [2, 3], kind: bias, magnitude: -0.10}
