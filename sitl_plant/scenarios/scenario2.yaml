name: scenario2
description: >-
  Paper Section 5, scenario 2: no load; 20 % gain fault (b* = 0.8, Eq. 13) on motors 2 and 3 at 35 s,
  then a 10 % bias fault on motors 2 and 3 at 60 s (decided sign: +0.10 of C_R, the motor over-speeds).
duration_s: 95
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
faults:
  - {t: 35, motors: [2, 3], kind: gain, magnitude: 0.8}
  - {t: 60, motors: [2, 3], kind: bias, magnitude: 0.10}
