name: scenario3
description: >-
  Paper Section 5, scenario 3: 8 kg of liquid AND the faults of scenario 2, while spraying at
  0.04 kg/s (2.4 L/min). Without spraying, 8 kg with b* = 0.8 on motors 2 and 3 leaves the
  roll/pitch-balanced thrust ~1 % short of hover in 35-60 s (see the params report).
duration_s: 95
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
payload:
  liquid_kg: 8.0
  spray_rate_kg_s: 0.04
  tank: {lx_m: 0.25, ly_m: 0.25, offset_frd_m: [0, 0, 0.15], damping_ratio: 0.05}
faults:
  - {t: 35, motors: [2, 3], kind: gain, magnitude: 0.8}
  - {t: 60, motors: [2, 3], kind: bias, magnitude: 0.10}
