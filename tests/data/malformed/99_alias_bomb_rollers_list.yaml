# expect: invalid YAML at line 11, column 15: aliases expand to more than 10000 nodes (an alias bomb?); a line, design or gain file needs few aliases or none
# the rollers list built from aliases of aliases (each level nine of the last)
x-rollers:
  - &r0
    - {name: unwind, kind: unwind, core_radius: 0.04, radius: 0.065, inertia: 8.5e-3, friction: 1e-3, torque_gain: 1.0}
    - {name: idler1, kind: idle, radius: 0.025, inertia: 1.1e-3, friction: 2.0e-4}
    - {name: lead, kind: driven, radius: 0.025, inertia: 1.1e-3, friction: 5.0e-4, torque_gain: 1.0}
    - {name: rewind, kind: rewind, core_radius: 0.02, radius: 0.026, inertia: 1.1e-3, friction: 1.0e-3}
  - &r1 [*r0, *r0, *r0, *r0, *r0, *r0, *r0, *r0, *r0]
  - &r2 [*r1, *r1, *r1, *r1, *r1, *r1, *r1, *r1, *r1]
  - &r3 [*r2, *r2, *r2, *r2, *r2, *r2, *r2, *r2, *r2]
  - &r4 [*r3, *r3, *r3, *r3, *r3, *r3, *r3, *r3, *r3]
  - &r5 [*r4, *r4, *r4, *r4, *r4, *r4, *r4, *r4, *r4]
line:
  name: pet-film-4roll
  web: {material: neo-hookean, youngs_modulus: 4.0e9, width: 0.3, thickness: 5.0e-5, density: 1390}
  speed: 1.0
  transport: kinematic
  wound_tension: 0.0
  master: lead
  rollers: *r5
  spans:
    - {name: s1, length: 0.75, tension: 14.0}
    - {name: s2, length: 1.2}
    - {name: s3, length: 1.25, tension: 14.0}
