# Aluminium-foil line, 5 spans: unwind -> pull (master) -> idler -> process 1 -> process 2 -> rewind.
#
# What it is: a stiff-web line where the recipe designs fall short and the PI needs tuning to
# its requirements (tensionctl tune).  It is NOT a model of a particular published line: every
# number is a typical value or chosen, as marked.
#
# What it exercises: a very stiff web (E A = 8.3e5 N, strain ~0.02 %), so the web-roller
# resonances sit close to the speed loops and the loops couple strongly through the web; four
# tension zones around a speed-controlled pull roller; a 4x radius range on both rolls.
#
# Key numbers (tensionctl params): strains 0.0145-0.0181 %, tensions 120-150 N, 3 m/s.
#
# Measured with tensionctl check over the default envelope (5 radius pairs over the roll) and
# both laws x both span models: the recipe PI (the entry without gain_scale) is unstable with
# the unwind near its core; the recipe LQR keeps 2.8 dB / 25 deg and the recipe MPC 0.2 dB.
# `tensionctl tune designs/foil-5span.yaml --controller pi` (from the recipe: delete gain_scale)
# finds the gain_scale below, which meets every requirement over the envelope.
line:
  name: foil-5span
  web:
    material: neo-hookean
    youngs_modulus: 6.9e10   # Pa; aluminium (typical 68-70 GPa)
    width: 0.6               # m; chosen
    thickness: 2.0e-5        # m; 20 um, a common converter foil gauge (chosen)
    density: 2700            # kg/m3; aluminium
  speed: 3.0                 # m/s; v_ref (180 m/min), chosen
  transport: mass-balance    # the classical span model (the default; kinematic: the paper's Eq. 12)
  roll_equation: momentum    # J dw/dt = sum of torques (the literature's roll balance; 'paper': Eqs. 1, 4)
  master: pull
  rollers:
    # Rolls: 6-inch (152.4 mm) cores.  Unwind full at 0.3 m (~1.5 km of foil; wound-web
    # inertia added by the model); rewind starting at 0.1 m.  inertia = core + shaft + motor, chosen.
    - {name: unwind, kind: unwind, core_radius: 0.0762, radius: 0.3, inertia: 8.0e-2, friction: 8.0e-3}
    # Pull roller (master) and process rollers: steel, R 100 mm, with motors (chosen).
    - {name: pull, kind: driven, radius: 0.1, inertia: 0.12, friction: 3.0e-3}
    # Idler: aluminium tube, R 50 mm (chosen).
    - {name: idler, kind: idle, radius: 0.05, inertia: 2.5e-3, friction: 3.0e-4}
    - {name: proc1, kind: driven, radius: 0.1, inertia: 0.10, friction: 3.0e-3}
    - {name: proc2, kind: driven, radius: 0.1, inertia: 0.10, friction: 3.0e-3}
    - {name: rewind, kind: rewind, core_radius: 0.0762, radius: 0.1, inertia: 8.0e-2, friction: 8.0e-3}
  spans:                     # lengths chosen
    - {name: s1, length: 2.0, tension: 120.0}   # N; unwind zone (chosen, 200 N/m)
    - {name: s2, length: 1.2}                   # pull -> idler
    - {name: s3, length: 1.5, tension: 150.0}   # N; process-1 zone
    - {name: s4, length: 2.0, tension: 150.0}   # N; process-2 zone
    - {name: s5, length: 2.5, tension: 120.0}   # N; rewind zone

controllers:
  # The recipe PI (40 rad/s speed loops, automatic tension crossovers) with the multipliers that
  # `tensionctl tune` found on its gains at every schedule radius (rounded to 4 digits): 400
  # evaluations in two runs of 200, the second started from the first's result.
  # The multipliers were found on the zone-at-a-time gains, so the file keeps that stage alone
  # (`coupling: zone`); the default `auto` would re-tune this PI on the whole line first (its
  # zone-at-a-time loops keep less than 6 dB and 30 deg at an actuator there) and the
  # multipliers would then scale other gains.
  - name: pi
    method: pi
    coupling: zone
    gain_scale: {proc1.ki_speed: 2.0, proc1.ki_tension: 3.364, proc1.kp_speed: 0.8409,
                 proc1.kp_tension: 4.0, proc2.ki_speed: 2.0, proc2.ki_tension: 0.5,
                 proc2.kp_speed: 2.0, proc2.kp_tension: 0.5, pull.ki_speed: 4.757,
                 pull.kp_speed: 13.45, rewind.ki_speed: 32.0, rewind.ki_tension: 0.125,
                 rewind.kp_speed: 4.0, rewind.kp_tension: 2.0, unwind.ki_speed: 2.0,
                 unwind.ki_tension: 16.0, unwind.kp_speed: 2.0}

requirements:
  gain_margin_db: 6
  phase_margin_deg: 35
  disk_margin: 0.1
  step: {overshoot_pct: 40, settling_time: 4.0, duration: 6.0}

# Line-speed change: 3 -> 3.6 m/s over 2 s (a 20 % speed-up on a stiff web).
scenarios:
  - name: speed-up
    duration: 6.0
    speed_ramps: [{start: 1.0, end: 3.0, size: 0.6}]
