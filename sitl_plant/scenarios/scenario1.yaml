name: scenario1
description: "Paper Section 5, scenario 1: 8 kg of liquid in the tank, no faults, no spraying."
duration_s: 95
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
payload:
  liquid_kg: 8.0
  spray_rate_kg_s: 0.0
  tank: {lx_m: 0.25, ly_m: 0.25, offset_frd_m: [0, 0, 0.15], damping_ratio: 0.05}
