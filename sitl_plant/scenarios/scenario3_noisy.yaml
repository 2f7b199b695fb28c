name: scenario3_noisy
description: >-
  Scenario 3 (8 kg liquid while spraying at 0.04 kg/s, 20 % gain fault on motors 2 and 3 at 35 s,
  +10 % bias fault on them at 60 s) with measurement noise of the size a Pixhawk-class EKF output
  shows (1-sigma, white, per sample): attitude 0.2 deg, body rates 0.3 deg/s, accelerometer
  0.05 m/s^2, position 2 cm, velocity 2 cm/s. Seeded: every run draws the same noise.
duration_s: 95
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
payload:
  liquid_kg: 8.0
  spray_rate_kg_s: 0.04
  tank: {lx_m: 0.25, ly_m: 0.25, offset_frd_m: [0, 0, 0.15], damping_ratio: 0.05}
faults:
  - {t: 35, motors: [2, 3], kind: gain, magnitude: 0.8}
  - {t: 60, motors: [2, 3], kind: bias, magnitude: 0.10}
sensors:
  seed: 7
  noise: {attitude_rad: 0.0035, gyro_rad_s: 0.0052, accel_m_s2: 0.05, pos_m: 0.02, vel_m_s: 0.02}
