# expect: invalid YAML at line 24, column 16: aliases expand to more than 10000 nodes (an alias bomb?); a line, design or gain file needs few aliases or none
# an alias bomb of mappings in the requirements section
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
requirements:
  a0: &g0 {x: 1, y: 2, z: 3}
  a1: &g1 {k0: *g0, k1: *g0, k2: *g0, k3: *g0, k4: *g0, k5: *g0, k6: *g0, k7: *g0, k8: *g0}
  a2: &g2 {k0: *g1, k1: *g1, k2: *g1, k3: *g1, k4: *g1, k5: *g1, k6: *g1, k7: *g1, k8: *g1}
  a3: &g3 {k0: *g2, k1: *g2, k2: *g2, k3: *g2, k4: *g2, k5: *g2, k6: *g2, k7: *g2, k8: *g2}
  a4: &g4 {k0: *g3, k1: *g3, k2: *g3, k3: *g3, k4: *g3, k5: *g3, k6: *g3, k7: *g3, k8: *g3}
  a5: &g5 {k0: *g4, k1: *g4, k2: *g4, k3: *g4, k4: *g4, k5: *g4, k6: *g4, k7: *g4, k8: *g4}
  a6: &g6 {k0: *g5, k1: *g5, k2: *g5, k3: *g5, k4: *g5, k5: *g5, k6: *g5, k7: *g5, k8: *g5}
