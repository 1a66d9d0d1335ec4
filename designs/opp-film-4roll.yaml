# OPP film, 4-roll line: unwind -> idler -> lead (master, driven) -> rewind.
#
# What it is: a small-strain film line at the operating point of the oriented-polypropylene
# (OPP) line of Giannoccaro et al. (2016), 14 N web tension at 1 m/s, as quoted in this
# project's brief (the paper itself was not consulted here).  It is NOT a model of that line:
# its Table 1 differs (a 1.2e-6 m2 cross-section against 6e-6 here, a 1.1e-3 kg m2 winder
# inertia against 5e-3, two driven rollers against one).  Only the 14 N and the 1 m/s come
# from it; every other number is a typical value or chosen, as marked.
#
# What it exercises: the small-strain end of the model (strain ~0.12 %, where the
# Neo-Hookean and Hookean laws agree to about 0.1 %, kappa_bar ~ kappa_bar*), an unwind zone
# with an idler in it (its second span takes the idler's drag), and a one-span rewind zone.
#
# Key numbers (tensionctl params): strain 0.117-0.118 % in every span, tensions 14.0-14.16 N,
# unwind brake -0.97 N m (full roll), lead 0.024 N m, rewind 0.65 N m.
line:
  name: opp-film-4roll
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
  spans:                     # lengths chosen, 0.75-1.25 m (a compact bench)
    - {name: s1, length: 0.75, tension: 14.0}   # N; unwind-zone setpoint, 14 N of Giannoccaro et al. (2016)
    - {name: s2, length: 1.2}                   # takes 14 N + idler drag
    - {name: s3, length: 1.25, tension: 14.0}   # N; rewind-zone setpoint, same 14 N

# Controllers compared on this line (tensionctl design / check / simulate).  At 0.12 % strain
# the Neo-Hookean and Hookean designs should nearly coincide.
controllers:
  - {name: pi, method: pi, material: neo-hookean, sample_time: 0.001}
  - {name: pi-hookean, method: pi, material: hookean, sample_time: 0.001}   # designed on kappa_bar*
  - {name: lqr, method: lqr, sample_time: 0.001}
  # MPC at 100 Hz; a slow disturbance estimate and a heavier input-rate weight buy margins
  - {name: mpc, method: mpc, sample_time: 0.01, horizon: 20, disturbance_gain: 0.02, input_rate_weight: 1.0}

# What `tensionctl check designs/` holds every controller to, on both plant laws.
requirements:
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.1
  step: {overshoot_pct: 30, settling_time: 2.0, duration: 5.0}   # measured: 4 % / 0.8 s (PI), 17 % / 0.2 s (MPC)

# A run with realistic sensors: +1 N on the unwind zone, load-cell noise and filtering.
scenarios:
  - name: noisy-step
    duration: 4.0
    tension_steps: [{span: s1, time: 1.0, size: 1.0}]
    noise: {tension: 0.02, speed: 1.0e-4}     # N, m/s (1 sigma)
    load_cell_filter: 0.002                   # s, load-cell amplifier time constant
