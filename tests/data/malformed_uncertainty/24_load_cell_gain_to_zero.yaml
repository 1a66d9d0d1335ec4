# expect: uncertainty.spans.s2.load_cell_gain: reaches 0; load_cell_gain must stay above 0
# a span's own gain spread that reaches 0
line:
  name: pet-film-4roll
  web: {material: neo-hookean, youngs_modulus: 4.0e9, width: 0.3, thickness: 5.0e-5, density: 1390}
  speed: 1.0
  transport: kinematic
  wound_tension: 0.0
  master: lead
  rollers:
    - {name: unwind, kind: unwind, core_radius: 0.04, radius: 0.065, inertia: 8.5e-3, friction: 1e-3, torque_gain: 1.0}
    - {name: idler1, kind: idle, radius: 0.025, inertia: 1.1e-3, friction: 2.0e-4}
    - {name: lead, kind: driven, radius: 0.025, inertia: 1.1e-3, friction: 5.0e-4, torque_gain: 1.0}
    - {name: rewind, kind: rewind, core_radius: 0.02, radius: 0.026, inertia: 1.1e-3, friction: 1.0e-3}
  spans:
    - {name: s1, length: 0.75, tension: 14.0}
    - {name: s2, length: 1.2}
    - {name: s3, length: 1.25, tension: 14.0}
controllers:
  - {name: pi, method: pi}
uncertainty:
  spans: {s2: {load_cell_gain: {range: [0.0, 1.1]}}}
