# Film line with a festoon accumulator for zero-speed roll changes:
# unwind -> 8-strand festoon (7 idlers, 4 on the carriage) -> pull roll (master) -> rewind.
#
# What it is: a PET film unwind that splices at standstill. The festoon's carriage is held at
# its top position by the unwind's drive (the dancer-position loop: the unwind trims its speed
# while the carriage's load, a constant-pressure cylinder, sets the strand tensions). In a roll
# change the unwind ramps to standstill, holds while the splice is made, and ramps back; the
# pull roll and the rewind run on at line speed and the carriage comes down, supplying the web
# (8 strands: 1 m of travel stores 8 m of web). Numbers chosen, typical of a narrow film
# converting line: 2 m/s, 36 um PET 0.5 m wide at about 100 N (0.1 % strain), 2.5 m strands,
# a 60 kg carriage (frame plus four rollers), a 1.6 m stroke: at 2 m/s it holds a stop of about
# 5.4 s with 1 s ramps (tensionctl reports the limit when a roll change asks for more).
#
# What it exercises: a carriage on 8 spans, the moving-roller term of Eq. 12 in every strand,
# the roll-change scenario (the accumulator's position setpoint follows the stop) and the
# requirement that the exit tension holds its band and the carriage stays in its stroke.
line:
  name: festoon-accumulator
  web:
    material: neo-hookean
    youngs_modulus: 4.5e9    # Pa; PET (biaxially oriented) 4-5 GPa: typical
    width: 0.5               # m; chosen
    thickness: 3.6e-5        # m; 36 um, a common PET gauge
    density: 1390            # kg/m3; PET
  speed: 2.0                 # m/s; chosen
  transport: mass-balance
  roll_equation: momentum
  master: pull
  rollers:
    - {name: unwind, kind: unwind, core_radius: 0.0762, radius: 0.2, inertia: 0.05, friction: 2.0e-3,
       torque_gain: 1.0}     # 6-inch core, a 0.2 m roll (about 1.4 km): chosen
    # festoon idlers: aluminium, R 40 mm; f1, f3, f5, f7 on the frame, f2, f4, f6 on the carriage
    - {name: f1, kind: idle, radius: 0.04, inertia: 8.0e-4, friction: 2.0e-4}
    - {name: f2, kind: idle, radius: 0.04, inertia: 8.0e-4, friction: 2.0e-4}
    - {name: f3, kind: idle, radius: 0.04, inertia: 8.0e-4, friction: 2.0e-4}
    - {name: f4, kind: idle, radius: 0.04, inertia: 8.0e-4, friction: 2.0e-4}
    - {name: f5, kind: idle, radius: 0.04, inertia: 8.0e-4, friction: 2.0e-4}
    - {name: f6, kind: idle, radius: 0.04, inertia: 8.0e-4, friction: 2.0e-4}
    - {name: f7, kind: idle, radius: 0.04, inertia: 8.0e-4, friction: 2.0e-4}
    - {name: pull, kind: driven, radius: 0.08, inertia: 6.0e-3, friction: 2.0e-3, torque_gain: 1.0}
    - {name: rewind, kind: rewind, core_radius: 0.0762, radius: 0.09, inertia: 0.05, friction: 2.0e-3,
       torque_gain: 1.0}
  carriages:
    - {name: festoon, spans: [st0, st1, st2, st3, st4, st5, st6, st7],
       mass: 60.0,           # kg; carriage frame and its rollers (chosen)
       damping: 50.0,        # N s/m; low-friction guides: moving at 0.25 m/s it adds 1.6 N per strand (chosen)
       preload: 800.5,       # N; cylinder at constant pressure: about 100 N per strand (the idlers' drag adds)
       position: 0.0,        # m; held at the top: full before a roll change
       stroke: [-1.6, 0.1]}  # m
  spans:
    - {name: st0, length: 2.5}
    - {name: st1, length: 2.5}
    - {name: st2, length: 2.5}
    - {name: st3, length: 2.5}
    - {name: st4, length: 2.5}
    - {name: st5, length: 2.5}
    - {name: st6, length: 2.5}
    - {name: st7, length: 2.5}
    - {name: out, length: 3.0, tension: 100.0}   # N; the rewind zone's setpoint

controllers:
  # The pull roll (master) sits between the festoon's eight strands and the rewind zone: with the
  # default 40 rad/s speed loop its loop-at-a-time phase margin is 17.7 deg with the unwind near its
  # core (tensionctl check); at 80 rad/s it keeps 34 deg (disk margin 0.30 -> 0.55).
  - {name: pi, method: pi, sample_time: 0.001, loops: {pull: {speed_bandwidth: 80.0}}}

requirements:
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.1
  # the rewind zone's tension step: settles in 2.7 s on the mass-balance plant, 4.5 s on the
  # kinematic one (tensionctl check, 2026-12-15)
  step: {overshoot_pct: 30, settling_time: 5.0, duration: 8.0}
  # the splice below, on every plant form and envelope point: the rewind zone within 2 % and the
  # carriage at least 5 cm from its end stops (measured: 0.46 % at the file's radii, 0.66 % at worst
  # over the roll; the carriage comes down 1.0 m of its 1.6 m and stays 0.1 m below its top stop)
  roll_change: {scenario: splice, tension_band_pct: 2.0, stroke_margin: 0.05}

# A zero-speed splice: the unwind ramps to standstill in 1 s from t = 1 s, holds 3 s while the
# splice is made, and ramps back in 1 s; the festoon supplies 8 m of web (2 m/s x 4 s,
# stored on 1 m of carriage travel). Measured (tensionctl simulate ... --scenario splice): the
# rewind tension within 0.46 %, the carriage down to -0.999 m, the web mass on the strands held to
# about 1e-8; the position loop's speed feed-forward (g N times the setpoint's rate) stops the
# unwind at 0.1 % of its speed, not past it (without it the unwind ran backwards at 12 %).
scenarios:
  - name: splice
    duration: 12.0
    roll_change: {carriage: festoon, start: 1.0, ramp: 1.0, hold: 3.0}
