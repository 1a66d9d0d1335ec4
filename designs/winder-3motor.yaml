# Three-motor winder: unwind -> idler -> traction (master) -> idler -> rewind.
#
# What it is: a winding bench with the structure of the three-motor unwind / traction /
# rewind system of Koc, Knittel, de Mathelin and Abba (IEEE Transactions on Control Systems
# Technology, 2002): two tension zones, a speed-controlled traction roller between them, an
# elastic plastic-film web.  Only that structure is taken from the paper (which was not
# consulted here); every number below is a typical value or chosen, as marked, and is NOT a
# parameter of that bench.
#
# What it exercises: a large roll-radius range.  The unwind starts full at 3.9x its core
# radius and the rewind starts just above its core, so roll inertia, the radius-dependent
# torque (t R) and the scaled R~, psi, xi of the rolls change a lot over a roll; full_radius
# is given explicitly on both rolls.  A softer plastic film (strain ~0.6-0.7 %) than the other
# film designs; two zones with different setpoints.
#
# Key numbers (tensionctl params): strains 0.57-0.58 % (unwind zone) / 0.71-0.72 % (rewind
# zone), tensions 17.8-22.2 N, 2 m/s; unwind R 0.15 m on a 38 mm core (ratio 3.95, brake
# -2.6 N m), rewind R 0.042 m (1.07 N m), traction -0.14 N m.
line:
  name: winder-3motor
  web:
    material: neo-hookean
    youngs_modulus: 2.5e8    # Pa; a low-density polyethylene film, typically 0.1-0.35 GPa (chosen)
    width: 0.25              # m; chosen
    thickness: 5.0e-5        # m; 50 um, chosen
    density: 920             # kg/m3; typical for LDPE
  speed: 2.0                 # m/s; v_ref, chosen
  transport: mass-balance    # the classical span model (the default; kinematic: the paper's Eq. 12)
  roll_equation: momentum    # J dw/dt = sum of torques (the literature's roll balance; 'paper': Eqs. 1, 4)
  master: traction
  rollers:
    # Unwind: 3-inch core (38 mm radius, typical), full roll 150 mm (chosen): ~1.4 km of film,
    # 15 kg; wound-web inertia 0.18 kg m2 added by the model.  inertia = core + chuck/shaft +
    # motor rotor (chosen).  Friction chosen.
    - {name: unwind, kind: unwind, core_radius: 0.038, radius: 0.15, full_radius: 0.15, inertia: 1.5e-2,
       friction: 3.0e-3, torque_gain: 1.0}
    # Idlers: aluminium tube, R 30 mm, 2.5 mm wall, 0.30 m face: m = 0.37 kg,
    # J = m (R^2 + Ri^2)/2 = 3.0e-4 kg m2.  Friction 1e-4 N m s/rad (chosen):
    # drag b v / R^2 = 0.22 N per idler, ~1 % of the setpoints.
    - {name: idler1, kind: idle, radius: 0.03, inertia: 3.0e-4, friction: 1.0e-4}
    # Traction (master): steel tube, R 50 mm, 5 mm wall, 0.30 m face: m = 3.5 kg,
    # J = 8.0e-3 kg m2, plus a motor rotor of ~2e-3 kg m2 (chosen) -> 1.0e-2.
    - {name: traction, kind: driven, radius: 0.05, inertia: 1.0e-2, friction: 1.5e-3, torque_gain: 1.0}
    - {name: idler2, kind: idle, radius: 0.03, inertia: 3.0e-4, friction: 1.0e-4}
    # Rewind: same core, starting at 42 mm (just above the core), full roll 150 mm (given
    # explicitly; it equals the default for equal cores).
    - {name: rewind, kind: rewind, core_radius: 0.038, radius: 0.042, full_radius: 0.15, inertia: 1.5e-2,
       friction: 3.0e-3, torque_gain: 1.0}
  spans:                     # lengths chosen, 0.6-0.9 m
    - {name: s1, length: 0.6}                  # unwind zone, upstream of idler1
    - {name: s2, length: 0.9, tension: 18.0}   # N; unwind-zone setpoint (chosen)
    - {name: s3, length: 0.9, tension: 22.0}   # N; rewind-zone setpoint (chosen)
    - {name: s4, length: 0.6}                  # rewind zone, downstream of idler2

# Controllers compared on this winder; unwind and rewind gains are scheduled over 5 radii
# from core to full roll (schedule_points default).
controllers:
  - {name: pi, method: pi, material: neo-hookean, sample_time: 0.001}
  - {name: pi-hookean, method: pi, material: hookean, sample_time: 0.001}
  - {name: lqr, method: lqr, sample_time: 0.001}
  - {name: mpc, method: mpc, sample_time: 0.005, horizon: 20, disturbance_gain: 0.02, input_rate_weight: 1.0}

requirements:
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.1

# A torque disturbance on the traction roller (a bearing or nip drag), during a run-down.
scenarios:
  - name: traction-drag
    duration: 5.0
    torque_steps: [{roller: traction, time: 1.0, size: 0.05}]   # N m
    radii: {unwind: 0.06}
