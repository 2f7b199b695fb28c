# Companion service defaults: the ONE place every default value lives.
# A user YAML (--config FILE) overlays this file key by key; unknown keys and bad values are
# rejected at load (companion/config.py names the key path). SI units; NED world, FRD body.

link:
  connection: "udpin:0.0.0.0:14540"   # pymavlink-style: udpin:HOST:PORT, udpout:HOST:PORT, /dev/ttyTHS1,921600
  system_id: 1                        # our MAVLink system id (same vehicle as the autopilot)
  component_id: 191                   # MAV_COMP_ID_ONBOARD_COMPUTER
  target_system: 1                    # the autopilot
  target_component: 1                 # MAV_COMP_ID_AUTOPILOT1
  heartbeat_hz: 1.0                   # companion HEARTBEAT rate (MAV_TYPE_ONBOARD_CONTROLLER)
  command_timeout_s: 0.5              # wait for COMMAND_ACK before resending
  command_retries: 3                  # resends after the first try
  connect_timeout_s: 10.0             # wait this long for the autopilot's first HEARTBEAT / sample
  sample_timeout_s: 0.5               # no state sample for this long (wall s) -> "link stalled" event
  link_loss_s: 3.0                    # nothing from the autopilot for this long (wall s) -> link lost: stop the flight
  max_sample_age_s: 0.1               # newest state sample older than this (wall s), or a gap this long between samples; range 2/rate_hz..1
                                      # (vehicle s): hold level at the thrust estimate; re-initialise the observers on resume
  input_limits:                       # inbound fields beyond these are refused and counted (docs/companion.md "Inbound validation")
    max_angle_rad: 3.1416             # |roll|, |pitch|, |yaw| (just above pi: the autopilot's yaw is in [-pi, pi])
    max_rate_rad_s: 50.0              # |body rate|
    max_position_m: 10000.0           # |LOCAL_POSITION_NED x, y, z|
    max_speed_m_s: 100.0              # |LOCAL_POSITION_NED vx, vy, vz|
    max_time_jump_s: 5.0              # an ATTITUDE more than this after the last (or not after it) needs a second to confirm it
  offboard_prestream_s: 0.5           # stream setpoints this long (vehicle time) before DO_SET_MODE OFFBOARD (PX4 needs >= 2 Hz)
  stream_rate_hz: 0.0                 # ATTITUDE_QUATERNION / LOCAL_POSITION_NED / ACTUATOR_OUTPUT_STATUS rate; 0 = loop.rate_hz
  signing_key: null                   # MAVLink 2 signing: 64 hex digits or "@FILE" (quote it); null = unsigned (docs/companion.md "Signing")
  signing_state: null                 # with a key: our and the autopilot's last signing timestamps, kept here (saved every second and at exit) so a replay after a restart is refused; null = signing-state.json in log.dir

loop:
  rate_hz: 1000.0                     # control rate; the plant's --rate-hz in SITL
  mode: lockstep                      # lockstep: one step per state sample | realtime: monotonic clock at rate_hz
  spin_s: 0.0001                      # realtime pacer: busy-wait the last 100 us before a deadline
  deadline_fraction: 1.0              # a step whose compute time exceeds this fraction of the period is a missed deadline
  headroom_check_s: 0.3               # `companion fly` (realtime): time the loop step this long at start, warn under 2x headroom; 0 = off
  lockstep_spin_s: 0.0                # lockstep, > 0: the loop reads its own socket and busy-polls at most this long (adaptive) before it
                                      # blocks; companion sitl gives the plant the same. 0: the reader thread's hand-over, blocking (faster
                                      # on shared cores, docs/mavlink.md "Lockstep waits"); try 0.0005 on a machine with free cores

output:
  mode: torque                        # torque: SET_ACTUATOR_CONTROL_TARGET (PX4 <= 1.13) | rates: our law commands body rates, SET_ATTITUDE_TARGET
                                      # (PX4 >= 1.14, ArduPilot) | attitude: SET_ATTITUDE_TARGET q (the autopilot's own attitude loop; controller px4)
  rate_loop_tau_s: [0.077, 0.077, 0.43] # rates mode: the autopilot's rate loop as a first-order lag per axis, s (bench/identify_rate_loop.py)
  rate_max_rad_s: [1.5, 1.5, 0.8]     # rates mode: |commanded body rate| limit per axis; keep <= the autopilot's MC_*RATE_MAX (range (0, 31.4]:
                                      # PX4's MC_*RATE_MAX <= 1800 deg/s)

controller:
  name: frbfnn-adrc                   # frbfnn-adrc | adrc | nneso-adrc | px4 (px4 implies output.mode attitude)

flight:
  mission: paper                      # paper (design notes §8, ~90 s) | hover-step (short test flight)
  duration_s: 0.0                     # stop after this much vehicle time since arming; 0 = when the mission is done
  autonomous: sitl                    # who arms and selects OFFBOARD: always (the companion) | sitl (the companion under `companion sitl`,
                                      # the pilot under `companion fly`) | never (the pilot, on the RC; docs/companion.md "Hand-over")
  disarm_timeout_s: 10.0              # after the mission, wait this long (vehicle s) for the autopilot's "landed"
  on_start_in_air: land               # started with the vehicle airborne (a restart in flight): no take-off; from the
                                      # measured state, land (descend to touchdown) | hold (hold the point until stopped)
  hover_step:                         # the short test mission (companion/control/mission.py Mission.hover_step)
    altitude_m: 2.0                   # take-off height above home; range 0.5..120
    step_ned: [1.0, 0.0, 0.0]         # position step flown after the first hover, m
    hold_s: 3.0                       # hover after take-off and after the step
    speed_mps: 1.0                    # peak speed of each segment; range (0, 20]

# ---- control core (companion/control/params.py: one YAML section per dataclass, same key names)
vehicle:                              # the airframe as the companion knows it (docs/architecture.md, Table 1)
  mass_kg: 26.8                       # airframe + empty tank (Table 1); range 0.02..1000
  payload_kg: 0.0                     # expected payload at take-off; the thrust integrator absorbs the rest
  gravity_mps2: 9.8                   # Table 1; range 9.7..10
  inertia_kgm2: [2.280, 2.280, 3.857] # Jxx, Jyy, Jzz (Table 1); g0 = 1/J per axis; range sqrt(J/mass_kg) 0.1 d..d + l (d = sqrt(2) l),
                                      # J_i <= J_j + J_k
  torque_max_nm: [125.6, 125.6, 4.0]  # normalised 1.0 of roll, pitch (2*l*F_max) and yaw (k_y) torque; range roll, pitch
                                      # 0.5..2 x l thrust_max_n/2, yaw (0, k thrust_max_n/2]
  thrust_max_n: 480.0                 # normalised thrust 1.0 (4 x 120 N); range thrust-to-weight 1.25..10 (PX4 MPC_THR_HOVER 0.8..0.1)
  mixer:                              # the autopilot's quad-X mixer, to rebuild the applied torque from its motor outputs
    arm_m: 0.523259                   # l = d/sqrt(2), d = 0.74 m (Table 1): roll/pitch arm of each motor; range 0.02..3.5
    yaw_moment_per_thrust_m: 0.044967 # k = C_m/c_T = 4.162e-5/9.2557e-4 (Table 1; c_T = K/(C_R+w_b)^2); range 0.001..0.5
    idle_speed_fraction: 0.190907     # w_b/(C_R+w_b) = 68.74/360.07 (Table 1): thrust F_max((1-r)s + r)^2 at throttle s
    output_range: [0.0, 1.0]          # ACTUATOR_OUTPUT_STATUS at throttle 0 and 1 ([1000, 2000] for PWM outputs)

attitude:
  law: ladrc                          # ladrc (Eq. 30) | backstepping (Eq. 60 as written) | backstepping-sound
  observer_input: motors              # motors: the torque the mixer applied, from ACTUATOR_OUTPUT_STATUS | command: the box-saturated command
  ladrc:
    settle_time_s: [0.5, 0.5, 2.0]    # T_settle per axis (roll, pitch, yaw); s_CL = -6/T_settle (Eq. 26-27); range 0.05..20,
                                      # and k_eso*6/T_settle <= 2 pi loop.rate_hz/10
    k_eso: 5.0                        # s_ESO = k_eso * s_CL (paper: 3..10); range 1..20
    observer: rate                    # rate (gyro-aided, the default: docs/decisions.md) | angle (the paper: the ESO measures the angle only)
  backstepping:
    k1: [8.0, 8.0, 3.0]               # Eq. 60 gains; stable iff k1*k2 > k3 - 1 and k3 < 2*k1*k2 (docs/control.md); k1, k2 range
                                      # (0, 2 pi loop.rate_hz/10]
    k2: [8.0, 8.0, 3.0]
    k3: [1.0, 1.0, 1.0]               # unused by backstepping-sound

network:                              # RBF network in the observer (Eqs. 31-42, design notes §6)
  neurons: 10                         # m
  kernel: gaussian                    # gaussian (Eq. 32) | cosine (Eq. 33)
  width: 1.0                          # Gaussian sigma, normalised input units
  kappa: 1.0e-6                       # cosine kernel kappa
  input_scale: [0.5, 2.0, 20.0]       # normalisation of angle rad, rate rad/s, z3 rad/s^2 (u by torque_max)
  q: 0.5                              # classical (q) / fractional (1-q) gradient mix of frbfnn-adrc
  nu: 0.9                             # fractional order (0, 1]
  step: 0.1                           # hbar of frbfnn-adrc (paper 0.01; x10 measured better, docs/control.md)
  step_frac: 0.1                      # hbar_nu, fractional step (Gamma(2-nu) folded in)
  classical_step: 0.1                 # hbar of nneso-adrc (q = 1), same tuned step for a fair comparison
  negative_weights: abs               # real-part | abs | sign: w^(1-nu) for w < 0
  weight_floor: 0.001                 # |w| floor inside w^(1-nu)
  fusion: residual                    # residual (f = z3 + gamma) | blend | off
  blend_lambda: 0.5                   # blend: f = lambda z3 + (1-lambda) gamma
  online: true                        # adapt every control step
  deriv_cutoff_hz: 20.0               # low-pass of the rate derivative that builds the target f; range (0, loop.rate_hz/2)
  gamma_limit: 20.0                   # |gamma| bound, rad/s^2
  model_file: default                 # default: the shipped trained model of the controller's rule (companion/models/; rates mode: untrained) | null: untrained | a model JSON
  weight_limit: 1000.0                # |weight| or |bias| past this, or a non-finite output: that axis flies on the plain observer (event)

position:                             # NED position P -> velocity PI -> thrust vector (per (horizontal, vertical)); ranges: PX4's
                                      # (mc_pos_control/*_params.c, docs/configuration.md)
  kp_pos: [1.0, 1.0]                  # 1/s; range 0.1..2, 0.1..1.5 (MPC_XY_P, MPC_Z_P)
  kp_vel: [2.0, 3.0]                  # 1/s; range 1.2..5, 2..15 (MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC)
  ki_vel: [0.4, 1.0]                  # 1/s^2; range 0..60, 0.2..3 (MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC)
  vel_max_xy_mps: 2.0                 # range 0.1..20 (MPC_XY_VEL_MAX)
  vel_max_z_mps: 1.0                  # range 0.5..4 (MPC_Z_VEL_MAX_DN)
  accel_max_xy_mps2: 4.0              # range 2..15 (MPC_ACC_HOR)
  integ_max_xy_mps2: 2.0              # range (0, vehicle.gravity_mps2]
  integ_max_z_mps2: 4.0               # absorbs the liquid mass / drain; range (0, vehicle.gravity_mps2]
  tilt_max_rad: 0.436                 # 25 deg; range 0.349..1.553 (MPC_TILTMAX_AIR 20..89 deg)
  thrust_min_n: 20.0                  # range (0, hover thrust (mass_kg + payload_kg) gravity_mps2)
  thrust_max_n: 460.0                 # range (hover thrust, vehicle.thrust_max_n]

mission:                              # paper path (design notes §8): take off to waypoints[0], fly, land
  waypoints_ned: [[0.0, 0.0, -2.0], [4.0, 0.0, -2.0], [4.0, 4.0, -2.0], [0.0, 4.0, -2.0], [0.0, 0.0, -2.0]]
  takeoff_speed_mps: 0.4              # with these speeds/holds the flight lasts 93.1 s; the faults at
  cruise_speed_mps: 0.5               # 35 s and 60 s fall mid-leg (docs/control.md "Mission"); speeds: range
                                      # (0, position.vel_max_z_mps] up and down, (0, position.vel_max_xy_mps] across
  land_speed_mps: 0.5                 # peak descent speed down to the crawl height; range (0, position.vel_max_z_mps]
  hold_s: 3.0
  yaw_rad: 0.0
  land_crawl_speed_mps: 0.3           # below land_crawl_height_m, to touchdown (PX4's MPC_LAND_CRWL); (0, min(land_speed_mps, 0.5)]
  land_crawl_height_m: 1.0            # above home (PX4's MPC_LAND_ALT3); > 0
  land_below_home_m: 0.5              # the crawl continues this far below home (a ground lower than home); > 0

excitation:                           # data collection (companion collect): attitude signal added to the setpoint in the path phase
  kind: none                          # none | doublet | chirp (companion/control/excitation.py)
  amplitude_rad: [0.0, 0.0, 0.0]      # roll, pitch, yaw amplitude, rad (<= 0.35)
  start_s: 0.0                        # mission time it starts, s
  period_s: 6.0                       # doublet: one per axis every period_s (each axis in its own third)
  pulse_s: 0.5                        # doublet: length of each sign, s
  f0_hz: 0.2                          # chirp: start frequency
  f1_hz: 2.0                          # chirp: end frequency
  sweep_s: 15.0                       # chirp: one sweep, repeated

log:
  dir: logs                           # MCAP flight logs go here
  flush_interval_s: 1.0               # close an MCAP chunk at least this often (crash loses <= this)
  max_mb: 0.0                         # one flight log at most this, MB (0 = no bound); beyond it logging stops as on a full disk, the flight goes on and reports from the loop's own record
  rotation:                           # `companion fly`, at start and after each flight: oldest flights deleted first (0 = bound off)
    max_total_mb: 8000.0              # all flight logs together at most this
    max_age_days: 180.0               # flights older than this are deleted (a season; bring them home before)
    min_free_mb: 1000.0               # delete oldest flights while the log disk has less free than this
    keep_newest: 3                    # the newest N flights are never deleted, whatever the bounds say

health:                               # HEARTBEAT system_status, STATUSTEXT and journal reports (docs/deploy.md "Health")
  period_s: 0.1                       # evaluate this often (wall s)
  deadline_miss_fraction: 0.05        # more than this fraction of a window's steps over their deadline: "deadline misses"
  window_s: 1.0                       # the window of deadline_miss_fraction (wall s)
  clear_s: 1.0                        # a condition is reported clear after it has been absent this long (wall s)

evaluate:                             # companion evaluate: seeded campaigns (docs/results.md); not used by a flight
  scenarios: [scenario1, scenario2, scenario3]   # plant scenario names or YAML files
  controllers: [px4, adrc, nneso-adrc, frbfnn-adrc]
  seeds: 5                            # seeds 0..N-1 for every scenario x controller
  workers: 0                          # flights at once in the local pool (each is a plant + a companion process); 0 = os.cpu_count()
  out_dir: results/campaign           # flight records, logs, table and figures; rerun = resume (by config hash)
  start_spread_m: 0.05                # a seed moves the start within this radius, m (sitl-plant run --start-spread-m)
  start_spread_yaw_deg: 2.0           # ... and turns it within +- this, deg (--start-spread-yaw-deg)
  sensor_noise:                       # a seed draws this white noise, 1-sigma per sample (--sensor-noise; as scenario3_noisy)
    attitude_rad: 0.0035              # 0.2 deg
    gyro_rad_s: 0.0052                # 0.3 deg/s
    accel_m_s2: 0.05
    pos_m: 0.02
    vel_m_s: 0.02
  trace_hz: 50.0                      # figure traces: paired state/setpoint samples kept per second
  envelope:                           # companion evaluate --envelope: loe sweep, hover-step mission, seed 0
    alpha_step: 0.1                   # loe alpha from 1 down to 0 in these steps
    motor_sets: ["1", "2,3"]          # one motor (front right), the paper's fault pair (the left motors)
    payloads_kg: [0.0, 8.0]           # liquid in the tank, kg (no spraying)
    fault_t_s: 6.0                    # plant time of the fault: in the hover after take-off
