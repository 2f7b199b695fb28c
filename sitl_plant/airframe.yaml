# Airframe of the crop-spraying quadrotor (paper Table 1). The ONE place for airframe defaults.
# SI units. Derived numbers (c_T, k, l, omega_max, F_max) are computed in airframe.py, not typed here.
mass_kg: 26.8            # m: airframe + empty tank, kg (Table 1); range 0.02..1000
gravity_m_s2: 9.8        # g: gravity, m/s^2 (Table 1); range 9.7..10
inertia_kg_m2: [2.280, 2.280, 3.857]   # J = diag(Jxx, Jyy, Jzz), kg m^2, about the airframe CG, FRD (Table 1); range
                                        # sqrt(J/m) 0.1 d..d + R, J_i <= J_j + J_k
arm_length_m: 0.74       # d: motor to centre (1/2 wheelbase), m (Table 1); roll/pitch arm l = d/sqrt(2) (X frame); range 0.03..5
drag_torque_coeff: 4.162e-5   # C_m: rotor drag torque per omega^2, N m/(rad/s)^2 (Table 1)
motor_gain_rad_s: 291.33      # C_R: throttle -> steady speed slope, omega_ss = C_R*sigma + omega_b, rad/s (Table 1); range tip
                              # speed (C_R + omega_b) R <= Mach 0.9
motor_idle_rad_s: 68.74       # omega_b (C_b): steady speed at sigma = 0 when armed, rad/s (Table 1)
motor_time_constant_s: 0.02   # T_m: first-order motor lag, s (Table 1); range 0.002..1, >= max_step_s/2.785 (RK4)
rotor_inertia_kg_m2: 0.0212   # J_m = J_RP: rotor + propeller inertia about its axis, kg m^2 (Table 1), Eq. 2
yaw_torque_limit_nm: 4.0      # k_y: read as the autopilot's yaw torque limit, N m (Table 1; decided: see docs/plant.md)
max_thrust_n: 120.0           # K: ONE motor's thrust at full throttle, N (Table 1; decided: gives c_T = K/(C_R+omega_b)^2);
                              # range thrust-to-weight 4K/(m g) 1.25..10 (PX4 MPC_THR_HOVER 0.8..0.1)
rotor_reaction_torque: true  # decided: body feels -J_m dOmega_g/dt about z when the rotors spin up/down (h = J_m Omega_g e_z);
                              # false = Eq. 2 as printed (rotor inertia only in the gyroscopic terms). See docs/decisions.md
max_step_s: 0.001             # RK4 substep limit, s (decided: design notes §2, 1 kHz or faster)
# ---- motor speed loop (docs/plant.md "Motors": derivation of the limits) ----
motor_model: first_order      # first_order = Table 1's lag as printed (unbounded shaft torque); torque_limited = the
                              # lag (omega_ss - omega)/T_m as long as the shaft torque J_m domega/dt + C_m omega^2 stays
                              # inside [-Q_brake, Q_max], else held at the limit. Decided: first_order stays the default
                              # until the companion's yaw loop and observer cope with a slew-limited motor (docs/plant.md
                              # "Motors": with torque_limited the network controllers lose control)
motor_torque_limit_nm: 10.8   # Q_max: peak driving shaft torque = K_t x the ESC's burst current, N m (decided: 2 x the
                              # drag torque at omega_max, C_m omega_max^2 = 5.40 N m, which it must exceed)
motor_brake_torque_nm: 10.8   # Q_brake: peak braking shaft torque of an active-braking ESC, N m (decided: = Q_max;
                              # 0 = an ESC that only coasts down)
# ---- aerodynamics (docs/plant.md "Aerodynamics": sources of the constants) ----
aerodynamics: true            # decided: rotor H-force/induced drag, body drag, rotor yaw damping on; false = the paper
rotor_radius_m: 0.381         # R: propeller radius, m, range 0.01..d/sqrt(2) (decided: 30 in props, the largest that clear their neighbours
                              # 1.047 m apart; gives a static C_T = 0.089)
rotor_h_force_ratio: 1.21     # kappa: rotor H-force + induced drag / thrust per advance ratio mu = V/(omega R); the
                              # in-plane force per rotor is -c_H omega v_perp, c_H = kappa c_T / R (PX4 Gazebo iris)
rotor_solidity_lift_slope: 0.57   # sigma*a: solidity 0.10 (2 blades, ~6 cm chord) x lift slope 5.7 /rad, 1/rad
                              # (decided); sets the hover heave damping of each rotor (docs/plant.md)
body_drag_area_m2: [0.25, 0.25, 0.40]   # C_D*A of hub + tank + legs along body x, y, z, m^2 (decided: C_D ~ 1 bluff body)
air_density_kg_m3: 1.225      # rho: ISA sea level, kg/m^3

# ESC telemetry (sitl_plant/esc.py; decided, docs/plant.md "ESC telemetry"): a 12S pack and KV 100 motors,
# the class of motor that turns a 30-inch rotor of Table 1 (omega_max 360 rad/s needs 34 V of back-EMF)
esc_motor_kv_rpm_per_v: 100.0     # KV, rev/min per volt; K_t = 60/(2 pi KV) = 0.0955 N m/A
esc_winding_resistance_ohm: 0.05  # R_w: phase winding resistance, ohm
esc_no_load_current_a: 0.5        # I_0: ESC + motor no-load current, A
battery_voltage_v: 44.4           # V_0: 12S Li-ion/LiPo pack, nominal, V
battery_resistance_ohm: 0.02      # R_b: pack internal resistance, ohm
# Ground contact (sitl_plant/ground_contact.py; decided, docs/plant.md "Ground contact")
ground_contact: spring_damper     # spring_damper: four legs on springs (touchdown speed, tilt, tip-over);
                                  # rigid: stop and level on touchdown (the model before, no bounce)
landing_gear_half_track_m: 0.35   # a: legs at (+-a, +-a, h) in FRD, m (a 0.70 m square footprint)
landing_gear_height_m: 0.45       # h: leg contact points below the CG, m (tip-over at atan(a/h) = 37.9 deg)
leg_stiffness_n_m: 10000.0        # k per leg: vertical mode sqrt(4k/m) = 38.6 rad/s (6.2 Hz) at 26.8 kg
leg_damping_n_s_m: 150.0          # c per leg: damping ratio 4c/(2 sqrt(4 k m)) = 0.29 at 26.8 kg
ground_friction_coeff: 0.6        # mu: skid on grass/soil (Coulomb, regularised below 0.05 m/s)
hard_landing_speed_m_s: 1.5       # touchdown sink speed reported as a hard landing, m/s
