# PET film coating/drying line, 9 rollers and 8 spans:
#   unwind -> guide1 -> infeed (process) -> coater (master) -> dryer1 -> dryer2 ->
#   outfeed (process) -> guide2 -> rewind
#
# What it is: a generic single-station coating line for PET film: an infeed nip ahead of the
# coater, the coater backing roll as the speed master, a dryer (two idlers in it) and an
# outfeed nip ahead of the winder.  It is NOT a model of a particular published line: the
# layout and every number are typical values or chosen, as marked.  Setpoints are chosen at
# 100-160 N per metre of width, a usual level for 50 um PET film.
#
# What it exercises: four tension zones (unwind, infeed process zone upstream of the master,
# outfeed process zone downstream of it, rewind), several idlers per zone, a three-span zone
# with its setpoint in the middle span, heavy rolls (a 124 kg unwind roll), and the classical
# mass-balance span model (transport: mass-balance) with a small tension wound into the unwind
# roll, so that the steady roller speeds differ slightly (by up to 0.06 %) from zone to zone.
#
# Key numbers (tensionctl params): strains 0.050-0.080 %, tensions 49.5-80 N, 2.5 m/s at the
# master (2.4985 m/s at the unwind); unwind R 0.25 m on a 76.2 mm core (brake -14.9 N m),
# rewind R 0.09 m (6.5 N m), coater 3.15 N m, infeed/outfeed -1.4 N m.
line:
  name: process-line-6span
  web:
    material: neo-hookean
    youngs_modulus: 4.0e9    # Pa; biaxially oriented PET film, typically about 4-5 GPa (lower value chosen)
    width: 0.5               # m; chosen
    thickness: 5.0e-5        # m; 50 um, a common coating-base gauge (chosen)
    density: 1390            # kg/m3; typical for PET
  speed: 2.5                 # m/s; v_ref (150 m/min), chosen
  transport: mass-balance    # the classical span model: web entering a span carries the upstream stretch
  roll_equation: momentum    # J dw/dt = sum of torques (the literature's roll balance; 'paper': Eqs. 1, 4)
  wound_tension: 20.0        # N; tension wound into the unwind roll (chosen, small: 40 N/m)
  master: coater
  rollers:
    # Rolls: 6-inch (152.4 mm) cores (typical for wide film).  Unwind full at 0.25 m (chosen):
    # ~124 kg of film, wound-web inertia 4.2 kg m2 added by the model.  inertia = core + shaft
    # + motor (chosen).  Friction chosen.
    - {name: unwind, kind: unwind, core_radius: 0.0762, radius: 0.25, inertia: 5.0e-2, friction: 5.0e-3,
       torque_gain: 1.0}
    # Idlers (guide1, dryer1, dryer2, guide2): aluminium tube, R 50 mm, 3 mm wall, 0.60 m face:
    # m = 1.5 kg, J = m (R^2 + Ri^2)/2 = 3.5e-3 kg m2.  Friction 5e-4 N m s/rad (chosen):
    # drag b v / R^2 = 0.5 N per idler, 1 % or less of the setpoints.
    - {name: guide1, kind: idle, radius: 0.05, inertia: 3.5e-3, friction: 5.0e-4}
    # Infeed and outfeed nips: steel tube, R 75 mm, 6 mm wall, 0.60 m face: m = 12.8 kg,
    # J = 6.6e-2 kg m2, plus a motor rotor of ~6e-3 kg m2 (chosen) -> 7.2e-2.
    - {name: infeed, kind: driven, radius: 0.075, inertia: 7.2e-2, friction: 2.0e-3, torque_gain: 1.0}
    # Coater backing roll (master): steel tube, R 100 mm, 8 mm wall, 0.60 m face: m = 22.7 kg,
    # J = 0.21 kg m2, plus a motor rotor of ~1e-2 kg m2 (chosen) -> 0.22.
    - {name: coater, kind: driven, radius: 0.10, inertia: 0.22, friction: 4.0e-3, torque_gain: 1.0}
    - {name: dryer1, kind: idle, radius: 0.05, inertia: 3.5e-3, friction: 5.0e-4}
    - {name: dryer2, kind: idle, radius: 0.05, inertia: 3.5e-3, friction: 5.0e-4}
    - {name: outfeed, kind: driven, radius: 0.075, inertia: 7.2e-2, friction: 2.0e-3, torque_gain: 1.0}
    - {name: guide2, kind: idle, radius: 0.05, inertia: 3.5e-3, friction: 5.0e-4}
    # Rewind: same core, starting at 90 mm (chosen); full_radius defaults to 0.2545 m (the radius
    # that holds all the web now on both rolls once the unwind is empty).
    - {name: rewind, kind: rewind, core_radius: 0.0762, radius: 0.09, inertia: 5.0e-2, friction: 5.0e-3,
       torque_gain: 1.0}
  spans:                     # lengths chosen, 1.0-3.0 m (dryer spans longest)
    - {name: s1, length: 1.0}                  # unwind zone, unwind -> guide1
    - {name: s2, length: 1.5, tension: 60.0}   # N; unwind-zone setpoint (chosen)
    - {name: s3, length: 1.2, tension: 80.0}   # N; infeed zone, coating tension (chosen)
    - {name: s4, length: 2.0}                  # outfeed zone: coater -> dryer1
    - {name: s5, length: 3.0, tension: 50.0}   # N; outfeed-zone setpoint, lower in the dryer (chosen)
    - {name: s6, length: 2.0}                  # dryer2 -> outfeed
    - {name: s7, length: 1.5}                  # rewind zone, outfeed -> guide2
    - {name: s8, length: 1.0, tension: 70.0}   # N; rewind-zone setpoint (chosen)

# Controllers compared on the process line.  Its two process zones sit either side of the
# master: with speed loops at 40 rad/s the master's and the infeed's loops keep only ~22 deg
# with the others closed (20 rad/s is unstable); at 80 rad/s they keep ~60 deg.
controllers:
  - {name: pi, method: pi, material: neo-hookean, sample_time: 0.001, speed_bandwidth: 80}
  - {name: pi-hookean, method: pi, material: hookean, sample_time: 0.001, speed_bandwidth: 80}
  # input_fraction 0.1 (default 0.5): the rewind's speed loop otherwise crosses at 1300 rad/s
  # and keeps 4.5 dB of gain margin at z = -1 (1 kHz); at 0.1, 8.6 dB and 52 deg.
  - {name: lqr, method: lqr, sample_time: 0.001, speed_deviation: 0.003, input_fraction: 0.1}
  # tension_weight 0.25 (default 1): the rewind loop keeps 8.5 dB / 32.6 deg / disk 0.50 on this
  # mass-balance plant and 8.4 dB / 32.5 deg on the kinematic one; at the default weight 5.96 dB /
  # 26.8 deg, and at 0.5 only 3.4 dB on the kinematic plant (a crossing pair at 197 rad/s).
  - {name: mpc, method: mpc, sample_time: 0.005, horizon: 20, disturbance_gain: 0.02, input_rate_weight: 1.0,
     tension_weight: 0.25}

requirements:
  gain_margin_db: 6
  phase_margin_deg: 25
  disk_margin: 0.08

# A coater drag disturbance (coating bead pulling on the web).
scenarios:
  - name: coater-drag
    duration: 5.0
    torque_steps: [{roller: coater, time: 1.0, size: 0.2}]   # N m
