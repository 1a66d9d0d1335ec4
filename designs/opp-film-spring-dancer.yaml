# OPP film line with a spring-loaded dancer under tension control: unwind -> dancer roller -> lead (master) -> rewind.
#
# What it is: the shipped 4-roll OPP film line (designs/opp-film-4roll.yaml; 14 N at 1 m/s) with
# its idler on a dancer carriage, the spans before and after it (s1, s2) lengthening by x each.
# A spring-loaded dancer under tension control (the carriage floats at x = (F0 - t1 - t2)/k
# with the zone's load cell on s1 holding the tension): Pagilla, Siraskar & Dwivedula (2007) model
# the dancer the same way (carriage mass, damping, spring, preload).  Carriage numbers chosen:
# a light aluminium dancer arm with its roller (1.5 kg moving mass), a gas spring of 400 N/m,
# a preload of 30 N (the spans carry 28.16 N, so the carriage rests 4.6 mm out), guide damping
# 25 N s/m, a stroke of +-50 mm.
#
# What it exercises: carriage states in the unwind zone's block (natural frequency about
# 21 Hz on the spans' and the spring's stiffness; tensionctl params), the moving-roller term of
# Eq. 12 in the mass balance, and every design method on a zone with a dancer.
line:
  name: opp-film-spring-dancer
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
       stroke: [-0.05, 0.05]}   # m
  spans:                     # lengths chosen, 0.75-1.25 m (a compact bench)
    - {name: s1, length: 0.75, tension: 14.0}   # N; unwind-zone setpoint, 14 N of Giannoccaro et al. (2016)
    - {name: s2, length: 1.2}                   # takes 14 N + idler drag
    - {name: s3, length: 1.25, tension: 14.0}   # N; rewind-zone setpoint, same 14 N

# Controllers compared on this line (tensionctl design / check / simulate): PI on both laws and an LQR.
controllers:
  - {name: pi, method: pi, material: neo-hookean, sample_time: 0.001}
  - {name: pi-hookean, method: pi, material: hookean, sample_time: 0.001}   # designed on kappa_bar*
  # integral_time 0.2 s (default 0.5): with the default the unwind zone's step settles in 3.62 s > 3.5
  # (tensionctl check, 2026-12-15); 0.2 s settles in 2.12 s with 20 %
  # overshoot and the same margins (7.57 dB, 49.9 deg)
  - {name: lqr, method: lqr, sample_time: 0.001, integral_time: 0.2}

# What `tensionctl check designs/` holds every controller to, on both plant laws.
requirements:
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.1
  # Settling relaxed from the 4-roll line's 2 s: a 1 N step must move the spring-loaded dancer
  # 2.5 mm (1/k per span), and the recipe PI settles in 2.95 s (tensionctl check, 2026-12-15);
  # `tensionctl tune --controller pi` found no gains meeting 2 s with 30 deg of phase margin over
  # the roll (150 evaluations: the best kept 26.7 deg).  A position-controlled dancer (the load
  # sets the tension) is the classical cure: designs/opp-film-dancer.yaml.
  step: {overshoot_pct: 30, settling_time: 3.5, duration: 6.0}

# A run with realistic sensors: +1 N on the unwind zone, load-cell noise and filtering.
scenarios:
  - name: noisy-step
    duration: 4.0
    tension_steps: [{span: s1, time: 1.0, size: 1.0}]
    noise: {tension: 0.02, speed: 1.0e-4}     # N, m/s (1 sigma)
    load_cell_filter: 0.002                   # s, load-cell amplifier time constant
