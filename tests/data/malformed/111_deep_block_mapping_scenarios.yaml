# expect: invalid YAML at line 69, column 51: lists and mappings nested more than 50 deep; a line, design or gain file needs at most 10 levels
# a scenarios section of block mappings nested 52 deep (indentation growing by one)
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
scenarios:
 k0:
  k1:
   k2:
    k3:
     k4:
      k5:
       k6:
        k7:
         k8:
          k9:
           k10:
            k11:
             k12:
              k13:
               k14:
                k15:
                 k16:
                  k17:
                   k18:
                    k19:
                     k20:
                      k21:
                       k22:
                        k23:
                         k24:
                          k25:
                           k26:
                            k27:
                             k28:
                              k29:
                               k30:
                                k31:
                                 k32:
                                  k33:
                                   k34:
                                    k35:
                                     k36:
                                      k37:
                                       k38:
                                        k39:
                                         k40:
                                          k41:
                                           k42:
                                            k43:
                                             k44:
                                              k45:
                                               k46:
                                                k47:
                                                 k48:
                                                  k49:
                                                   k50:
                                                    k51:
                                                     v: 1
