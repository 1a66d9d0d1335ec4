# Elastic nonwoven, large-strain line: unwind -> idler -> infeed (master) -> idler ->
# draw roll (process) -> idler -> rewind.
#
# What it is: the paper's motivating case, a low-modulus nonwoven/elastic web transported at
# large strain (30-100 %), where the Neo-Hookean law t = G A (lambda - 1/lambda^2), G = E/3,
# and the Hookean law part ways.  It is NOT a model of a particular published line: the
# layout, the modulus, the cross-section, the rollers and the setpoints are chosen or typical
# values, as marked.  The effective modulus of an elastic nonwoven is of order 0.5-3 MPa;
# 1 MPa is chosen.
#
# What it exercises: three tension zones at three different large strains (unwind ~35 %,
# process/draw zone ~80 %, rewind ~50 %; kappa_bar ~1.4-2, where Neo-Hookean and Hookean
# linear stiffness differ by tens of per cent), a process zone downstream of the master, an
# idler in each zone, a thick (0.5 mm) low-density web on large rolls (wound-mass terms).
# With the mass-balance span model (the default, used here) the draw roll runs ~1.34x faster
# than the infeed (draw ratio) and the unwind ~0.74x: speeds follow the stretches.
#
# Key numbers (tensionctl params): strains 34.2-34.5 % (unwind zone), 79.2-79.8 % (process),
# 50.0-50.4 % (rewind); tensions 32.75-62 N; 2 m/s; unwind R 0.25 m on a 38.1 mm core
# (brake -8.2 N m), rewind R 0.06 m (2.7 N m).
line:
  name: nonwoven-large-strain
  web:
    material: neo-hookean
    youngs_modulus: 1.0e6    # Pa; effective E = 3G of an elastic nonwoven, order 0.5-3 MPa (chosen)
    width: 0.25              # m; chosen
    thickness: 5.0e-4        # m; 0.5 mm, in the typical 0.3-1 mm range of such webs (chosen)
    density: 150             # kg/m3; apparent density, typical 100-200 for a lofty nonwoven (chosen)
  speed: 2.0                 # m/s; v_ref, chosen
  transport: mass-balance    # the classical span model (the default; kinematic: the paper's Eq. 12)
  roll_equation: momentum    # J dw/dt = sum of torques (the literature's roll balance; 'paper': Eqs. 1, 4)
  master: infeed
  rollers:
    # Unwind: 3-inch core (typical); full roll of radius 0.25 m (chosen): 7.2 kg of web,
    # wound-web inertia 0.23 kg m2 added by the model.  inertia = core + shaft + motor, chosen.
    - {name: unwind, kind: unwind, core_radius: 0.0381, radius: 0.25, inertia: 1.0e-2, friction: 2.0e-3,
       torque_gain: 1.0}
    # Idlers: aluminium tube, R 40 mm, 3 mm wall, 0.30 m face: m = 0.59 kg,
    # J = m (R^2 + Ri^2)/2 = 8.7e-4 kg m2.  Friction 2e-4 N m s/rad (chosen): drag
    # b v / R^2 = 0.25 N per idler, under 1 % of the setpoints.
    - {name: idler1, kind: idle, radius: 0.04, inertia: 8.7e-4, friction: 2.0e-4}
    # Driven rollers: steel tube, R 50 mm, 4 mm wall, 0.30 m face: m = 2.8 kg, J = 6.6e-3 kg m2,
    # plus a motor rotor of ~1.4e-3 kg m2 (chosen) -> 8.0e-3.  Friction 1e-3 (chosen).
    - {name: infeed, kind: driven, radius: 0.05, inertia: 8.0e-3, friction: 1.0e-3, torque_gain: 1.0}
    - {name: idler2, kind: idle, radius: 0.04, inertia: 8.7e-4, friction: 2.0e-4}
    - {name: draw, kind: driven, radius: 0.05, inertia: 8.0e-3, friction: 1.0e-3, torque_gain: 1.0}
    - {name: idler3, kind: idle, radius: 0.04, inertia: 8.7e-4, friction: 2.0e-4}
    # Rewind: same core, starting at 60 mm (chosen); full_radius defaults to 0.2543 m (the radius
    # that holds all the web now on both rolls once the unwind is empty).
    - {name: rewind, kind: rewind, core_radius: 0.0381, radius: 0.06, inertia: 1.0e-2, friction: 2.0e-3,
       torque_gain: 1.0}
  spans:
    # Setpoints chosen for the target stretches with G A = (1e6/3)(0.25)(5e-4) = 41.7 N:
    # 33 N -> lambda 1.345; 62 N -> lambda 1.799; 44 N -> lambda 1.500.  Lengths chosen, 0.8-1.5 m.
    - {name: s1, length: 0.8}                  # unwind zone, upstream of idler1
    - {name: s2, length: 1.0, tension: 33.0}   # N; unwind-zone setpoint (strain ~35 %)
    - {name: s3, length: 1.5}                  # process (draw) zone
    - {name: s4, length: 1.5, tension: 62.0}   # N; process-zone setpoint (strain ~80 %)
    - {name: s5, length: 1.0, tension: 44.0}   # N; rewind-zone setpoint (strain ~50 %)
    - {name: s6, length: 0.8}                  # rewind zone, downstream of idler3

# Controllers compared at large strain, where the Neo-Hookean kappa_bar and the Hookean
# kappa_bar* differ by 54-86 %: pi-hookean is the design a Hookean model would give.
controllers:
  # PI loops tuned for 70 deg (default 60): with 60 the rewind zone's tension loop keeps only
  # 5.7 dB / 16.9 deg on the kinematic (Eq. 12) plant, whose idler modes are barely damped;
  # with 70 the worst over both laws and span models is 24 dB / 40.6 deg / disk 0.47 (pi) and
  # 32.7 dB / 48.1 deg / 0.74 (pi-hookean).
  - {name: pi, method: pi, material: neo-hookean, sample_time: 0.001, phase_margin: 70.0}
  - {name: pi-hookean, method: pi, material: hookean, sample_time: 0.001, phase_margin: 70.0}
  # LQR input weight: 1/(0.1 x torque limit)^2.  With the default 0.5 the rewind's speed loop
  # crosses at ~1200 rad/s, within 3x of the 1 kHz Nyquist frequency, and keeps only 4.8 dB of
  # gain margin at z = -1; at 0.1 it keeps 9.7 dB and 70 deg, with the same step response
  # (overshoot 20-40 %, IAE within 6 %).
  - {name: lqr, method: lqr, sample_time: 0.001, input_fraction: 0.1}
  - {name: lqr-hookean, method: lqr, material: hookean, sample_time: 0.001, input_fraction: 0.1}
  # MPC designed on the Hookean kappa_bar* with a 40-step (0.4 s) horizon.  Held over the whole
  # roll (check's default envelope) on all four plant forms, the one designed on the Neo-Hookean
  # kappa_bar was unstable on the kinematic Neo-Hookean plant with the unwind half empty (horizon
  # 20 or 40 alike, before the margin guard); the kappa_bar* design kept at worst 2.06 dB /
  # 23.7 deg / disk 0.22 with the file's input-change weight 0.01.  The margin guard
  # (guard_margins, default) raises that weight to 2.56 (6 dB / 30 deg at the design radii and
  # at both ends of the roll), and over the roll and the four forms it keeps 3.90 dB / 30.6 deg /
  # disk 0.365 (the kinematic Hookean plant the worst).
  - {name: mpc, method: mpc, material: hookean, sample_time: 0.01, horizon: 40}

requirements:
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.1
  controllers:
    # The soft web's idler modes (14-23 rad/s, lightly damped) leave the offset-free MPC at
    # 100 Hz, over the roll, with 7.2 dB / 41.2 deg / disk 0.61 on the Neo-Hookean mass-balance
    # plant, 5.6 dB / 30.2 deg / 0.45 on the Hookean one, 4.5 dB / 45.1 deg / 0.47 and 3.8 dB /
    # 28.9 deg / 0.35 on the kinematic plants: at 30-80 % strain the model law and the span model
    # matter.  These floors, 10-15 % below what it keeps, guard against erosion; they are not a
    # recommendation.
    mpc: {gain_margin_db: 3.3, phase_margin_deg: 25, disk_margin: 0.3}

# Line-speed change at large strain: 2 -> 2.4 m/s over 2 s.
scenarios:
  - name: speed-up
    duration: 6.0
    speed_ramps: [{start: 1.0, end: 3.0, size: 0.4}]
