# OPP film line with an active dancer: unwind -> dancer roller -> lead (master) -> rewind.
#
# What it is: designs/opp-film-spring-dancer.yaml (the shipped 4-roll OPP film line, 14 N at
# 1 m/s, with its idler on a spring-loaded dancer under tension control) with a force actuator on
# the dancer carriage: F = F0 + force_gain * u_dancer (issue 15's actuated carriage).  The
# actuator is a voice-coil (moving-coil linear) motor, input u its current in A: force constant
# 10 N/A and 40 N peak force (chosen: the class of small linear voice-coil actuators, a few to
# some tens of N/A and tens of N peak).  Everything else is the spring-dancer file's.
#
# What it exercises: the carriage's force input in every engine and linear form; the PI's
# active-dancer loop (tensionctl.design.pi.active: the force feeds back the s1 load cell's error
# and the carriage speed, Dwivedula, Zhu & Pagilla 2006's active dancer), which raises the
# carriage's mode from 21 Hz to about 3x (frequency_ratio 3, damping_ratio 0.4, the defaults)
# and cuts the tension's response to entry disturbances above the passive dancer's frequency
# (tests/design/test_active_dancer.py); the LQR with the force input in the unwind zone's block
# (Bryson weight on the 40 N rating).
line:
  name: opp-film-active-dancer
  web:
    material: neo-hookean
    youngs_modulus: 2.0e9    # Pa; OPP (BOPP, machine direction) is typically 1.7-2.5 GPa: mid value chosen
    width: 0.3               # m; chosen (a narrow pilot-line web)
    thickness: 2.0e-5        # m; 20 um, a typical packaging-grade OPP gauge (chosen)
    density: 905             # kg/m3; typical for polypropylene
  speed: 1.0                 # m/s; v_ref, the 1 m/s of Giannoccaro et al. (2016)
  transport: mass-balance    # the classical span model (the default; kinematic: the paper's Eq. 12)
  roll_equation: momentum    # J dw/dt = sum of torques (the literature's roll balance; 'paper': Eqs. 1, 4)
  master: lead               # the driven roller under speed control
  rollers:
    # Rolls: 3-inch (76.2 mm) cores, the common industry size.  Unwind wound from 38.1 mm to
    # 70 mm (about 1.45 km of 20 um film; wound-web inertia 9.3e-3 kg m2 added by the model).
    # inertia = core + shaft + motor rotor, chosen (a cardboard core is ~4e-4 kg m2, a small
    # servo motor rotor and shaft a few 1e-3 kg m2).  Friction: chosen, small bearing drag.
    - {name: unwind, kind: unwind,
       core_radius: 0.0381,  # m; 3-inch core (typical)
       radius: 0.07,         # m; full unwind roll (chosen); full_radius defaults to this
       inertia: 5.0e-3,      # kg m2; core + motor, chosen
       friction: 1.0e-3,     # N m s/rad; chosen
       torque_gain: 1.0}     # N m per unit input (input is torque)
    # Idler: aluminium tube, R 25 mm, 2 mm wall, 0.35 m face: m = 0.29 kg,
    # J = m (R^2 + Ri^2)/2 = 1.6e-4 kg m2; 2.0e-4 with shaft/bearings (rounded up, chosen).
    # Friction 1e-4 N m s/rad: the idler drag b v / R^2 = 0.16 N, ~1 % of the setpoint (chosen).
    - {name: idler1, kind: idle, radius: 0.025, inertia: 2.0e-4, friction: 1.0e-4}
    # Lead (master): steel tube, R 25 mm, 3 mm wall, 0.35 m face: m = 1.2 kg,
    # J = 6.8e-4 kg m2, plus a motor rotor of ~5e-4 kg m2 (chosen) -> 1.2e-3.
    - {name: lead, kind: driven, radius: 0.025, inertia: 1.2e-3, friction: 5.0e-4, torque_gain: 1.0}
    # Rewind: same core, starting near the core (45 mm, chosen); full_radius defaults to the
    # radius that holds all the web now on both rolls once the unwind is empty (74 mm).
    - {name: rewind, kind: rewind, core_radius: 0.0381, radius: 0.045, inertia: 5.0e-3, friction: 1.0e-3,
       torque_gain: 1.0}
  carriages:
    - {name: dancer, spans: [s1, s2],   # the idler rides on the dancer: both its spans lengthen by x
       mass: 1.5,          # kg; carriage arm plus roller (chosen)
       damping: 25.0,      # N s/m; guide and gas-spring damping (chosen)
       stiffness: 400.0,   # N/m; gas spring (chosen)
       preload: 30.0,      # N; the spans carry 28.16 N: rests at x = 4.6 mm
       stroke: [-0.05, 0.05],   # m
       force_gain: 10.0,   # N per unit input (A): the voice coil's force constant (chosen)
       force_limit: 40.0}  # N; its peak force (chosen): |u_dancer| <= 4 A
  spans:                     # lengths chosen, 0.75-1.25 m (a compact bench)
    - {name: s1, length: 0.75, tension: 14.0}   # N; unwind-zone setpoint, 14 N of Giannoccaro et al. (2016)
    - {name: s2, length: 1.2}                   # takes 14 N + idler drag
    - {name: s3, length: 1.25, tension: 14.0}   # N; rewind-zone setpoint, same 14 N

# Controllers compared on this line (tensionctl design / check / simulate): PI on both laws and an LQR.
# tensionctl check, 2026-12-25, over the roll (worst of both laws and span models): pi 11.4 dB /
# 45.8 deg (the force loop u_dancer sets both), disk 0.81, step 5.6 % and 2.15 s (the spring
# dancer's passive PI: 2.95 s); lqr 7.5 dB / 54.1 deg, 6.6 % and 0.16 s.
controllers:
  # active_dancer defaults: frequency_ratio 3 (the carriage's 21 Hz mode raised to 63 Hz),
  # damping_ratio 0.7 (0.4 leaves the force loop 26.6 deg of phase margin)
  - {name: pi, method: pi, material: neo-hookean, sample_time: 0.001}
  - {name: pi-hookean, method: pi, material: hookean, sample_time: 0.001}   # designed on kappa_bar*
  - {name: lqr, method: lqr, sample_time: 0.001, integral_time: 0.2}   # the spring dancer's LQR; u_dancer in the unwind block

# What `tensionctl check designs/` holds every controller to, on both plant laws: the spring
# dancer's requirements (its passive PI needs the 3.5 s settling; the active one settles in 2.15 s).
requirements:
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.1
  step: {overshoot_pct: 30, settling_time: 3.5, duration: 6.0}

# A run with realistic sensors: +1 N on the unwind zone, load-cell noise and filtering.
scenarios:
  - name: noisy-step
    duration: 4.0
    tension_steps: [{span: s1, time: 1.0, size: 1.0}]
    noise: {tension: 0.02, speed: 1.0e-4}     # N, m/s (1 sigma)
    load_cell_filter: 0.002                   # s, load-cell amplifier time constant
