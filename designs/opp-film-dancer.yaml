# OPP film line with a dancer under position control: unwind -> dancer roller -> lead (master) -> rewind.
#
# What it is: the shipped 4-roll OPP film line (designs/opp-film-4roll.yaml; 14 N at 1 m/s) with
# its idler on a weight-loaded dancer, the classical arrangement of converting lines: the dancer's
# load sets the tension of the unwind zone (t1 + t2 = F0, so s1 carries no tension setpoint and
# no load cell) and the unwind drive trims its speed to hold the dancer at mid-stroke (the
# dancer-position loop; Pagilla, Siraskar & Dwivedula 2007, Kuhm & Knittel 2010).  Carriage
# numbers chosen: a light aluminium dancer arm with its roller (1.5 kg moving mass), a dead-weight
# or constant-pressure cylinder load of 28.16 N (14 N in s1 plus 14.16 N in s2: the idler's drag
# adds 0.16 N), guide damping 25 N s/m, no spring, a stroke of +-50 mm, setpoint x = 0.
#
# What it exercises: a zone whose regulated output is a carriage position (x_dancer, reference
# r_x_dancer), the carriage states in the zone's block (natural frequency about 21 Hz on the
# spans' stiffness: tensionctl params), the moving-roller term of Eq. 12 in the mass balance.
line:
  name: opp-film-dancer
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
       preload: 28.16,     # N; weights (or a cylinder at constant pressure): t1 + t2 at rest
       position: 0.0,      # m; the dancer-position loop holds it at mid-stroke
       stroke: [-0.05, 0.05]}   # m
  spans:                     # lengths chosen, 0.75-1.25 m (a compact bench)
    - {name: s1, length: 0.75}                  # the dancer's load sets it: 14 N
    - {name: s2, length: 1.2}                   # takes 14 N + idler drag
    - {name: s3, length: 1.25, tension: 14.0}   # N; rewind-zone setpoint, same 14 N

# Controllers compared on this line (tensionctl design / check / simulate): PI on both laws and an LQR.
controllers:
  - {name: pi, method: pi, material: neo-hookean, sample_time: 0.001}
  - {name: pi-hookean, method: pi, material: hookean, sample_time: 0.001}   # designed on kappa_bar*
  - {name: lqr, method: lqr, sample_time: 0.001}   # the dancer's x, xdot in the unwind zone's block; integrates x

# What `tensionctl check designs/` holds every controller to, on both plant laws.
requirements:
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.1
  step: {overshoot_pct: 30, settling_time: 2.0, duration: 5.0}   # the rewind zone's tension step
  # The unwind 0.2 mm out of round (scenario runout): every span's tension ripple at the roll's
  # rotation frequency (2.3 Hz full, 4.2 Hz at the core) within 1 % of its steady tension (chosen:
  # a tight converting-line tolerance).  Measured over the roll and the four plant forms: 0.62 %
  # worst (s1, the roll near its core; PI and LQR alike), 0.25 % with the roll full.  The same line
  # with its idler fixed (opp-film-4roll.yaml) ripples 1.7 % in s1 with the roll full
  # (tests/verify/test_eccentric_run.py: the dancer cuts the ripple 7x in s1, 8.5x in s3).
  eccentric_roll: {ripple_pct: 1.0, scenario: runout}

# A run with realistic sensors: +1 N on the rewind zone, load-cell noise and filtering.
scenarios:
  - name: noisy-step
    duration: 4.0
    tension_steps: [{span: s3, time: 1.0, size: 1.0}]
    noise: {tension: 0.02, speed: 1.0e-4}     # N, m/s (1 sigma)
    load_cell_filter: 0.002                   # s, load-cell amplifier time constant
  # An out-of-round unwind: 0.2 mm run-out (a typical wound roll's; the built-in eccentric-roll's),
  # long enough that the run's second half holds 11-20 whole revolutions over the roll.
  - name: runout
    duration: 10.0
    eccentric_roll: {roller: unwind, eccentricity: 2.0e-4, phase: 0.0}   # m, rad
