name: hover
description: No load, no faults, 20 s. For tests and first integration.
duration_s: 20
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
