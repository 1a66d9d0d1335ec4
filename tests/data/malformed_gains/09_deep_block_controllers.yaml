# expect: invalid YAML at line 58, column 99: lists and mappings nested more than 50 deep; a line, design or gain file needs at most 10 levels
# a controllers section of compact block lists nested 70 deep
schema_version: 1
tensionctl_version: 0.1.0
line:
  name: opp-film-4roll
  fingerprint: sha256:812bfada0bd3cffdb8b2cfedc30a49ae9eab870b0fc0154e9362f82b02d1c900
  parameters:
    web.material: neo-hookean
    web.youngs_modulus: 2000000000.0
    web.width: 0.3
    web.thickness: 2.0e-05
    web.density: 905.0
    speed: 1.0
    transport: kinematic
    wound_tension: 0.0
    master: lead
    rollers[0].name: unwind
    rollers[0].kind: unwind
    rollers[0].inertia: 0.005
    rollers[0].friction: 0.001
    rollers[0].torque_gain: 1.0
    rollers[0].core_radius: 0.0381
    rollers[0].full_radius: 0.07
    rollers[1].name: idler1
    rollers[1].kind: idle
    rollers[1].radius: 0.025
    rollers[1].inertia: 0.0002
    rollers[1].friction: 0.0001
    rollers[1].torque_gain: null
    rollers[1].core_radius: null
    rollers[1].full_radius: null
    rollers[2].name: lead
    rollers[2].kind: driven
    rollers[2].radius: 0.025
    rollers[2].inertia: 0.0012
    rollers[2].friction: 0.0005
    rollers[2].torque_gain: 1.0
    rollers[2].core_radius: null
    rollers[2].full_radius: null
    rollers[3].name: rewind
    rollers[3].kind: rewind
    rollers[3].inertia: 0.005
    rollers[3].friction: 0.001
    rollers[3].torque_gain: 1.0
    rollers[3].core_radius: 0.0381
    rollers[3].full_radius: 0.07
    spans[0].name: s1
    spans[0].length: 0.75
    spans[0].tension: 14.0
    spans[1].name: s2
    spans[1].length: 1.2
    spans[1].tension: null
    spans[2].name: s3
    spans[2].length: 1.25
    spans[2].tension: 14.0
controllers:
- - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - - x
