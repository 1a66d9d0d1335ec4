# The Monte Carlo benchmark's line as a design file, for a full sweep from the command line:
#   tensionctl sweep benchmarks/montecarlo-5span.yaml --controller pi --samples 100000 --scenario step10 -o DIR
# The line is tensionctl.studies.bench.generated_line(5) (the closed-loop benchmark's), the PI as there
# (no feed-forward, one schedule point, limits out of reach), a 1 N step at 0.5 s in a 10 s run at 1 kHz,
# and the spreads of bench monte-carlo (modulus ±20 %, every friction ±50 %, inertia ±20 %, span length ±5 %).
# Only tensionctl sweep reads the uncertainty section (the other commands refuse it for now).
line:
  name: generated-5
  web:
    material: neo-hookean
    youngs_modulus: 2000000000.0
    width: 0.3
    thickness: 2.0e-05
    density: 905
  speed: 1.0
  rollers:
  - name: unwind
    kind: unwind
    radius: 0.08
    inertia: 0.008
    friction: 0.001
    core_radius: 0.04
  - name: r1
    kind: idle
    radius: 0.03
    inertia: 0.0012
    friction: 0.0003
  - name: r2
    kind: driven
    radius: 0.03
    inertia: 0.0012
    friction: 0.0003
  - name: r3
    kind: idle
    radius: 0.03
    inertia: 0.0012
    friction: 0.0003
  - name: r4
    kind: driven
    radius: 0.03
    inertia: 0.0012
    friction: 0.0003
  - name: rewind
    kind: rewind
    radius: 0.05
    inertia: 0.008
    friction: 0.001
    core_radius: 0.04
  spans:
  - name: s0
    length: 0.8
    tension: 20.0
  - name: s1
    length: 0.8
  - name: s2
    length: 0.8
    tension: 20.0
  - name: s3
    length: 0.8
  - name: s4
    length: 0.8
    tension: 20.0
controllers:
- name: pi
  method: pi
  feedforward: false
  schedule_points: 1
  torque_limits:
    unwind: 1000000.0
    r2: 1000000.0
    r4: 1000000.0
    rewind: 1000000.0
scenarios:
- name: step10
  duration: 10.0
  tension_steps:
  - span: s0
    time: 0.5
    size: 1.0
uncertainty:
  web:
    youngs_modulus:
      relative: 0.2
  friction:
    relative: 0.5
  inertia:
    relative: 0.2
  span_length:
    relative: 0.05
