# The vRTHS benchmark's case 1 (as rths_case1_sample.yaml) with the building as an OpenSees
# model (config/opensees/vrths_case1.py) stepped by OpenSees: Newmark's average acceleration,
# the benchmark's held force and ground acceleration as step loads (docs/methods.md, OpenSees
# models in partitioned mode). Its J1-J9 are the exact discretisation's to the integrator's
# error:
#   rths run config/vrths/rths_case1_sample_opensees.yaml --out runs/vrths_case1_opensees
/**:
  ros__parameters:
    loop_rate_hz: 4096.0
    sampling: end_of_hold

substructure:
  ros__parameters:
    mode: partitioned
    partitioned:
      case_file: ../opensees/vrths_case1.py
      integrator: opensees
      ground_file: ../../data/ground_motions/vrths/elcentro_accel_unscaled.csv
      ground_scale: 0.4

compensator:
  ros__parameters: {type: sample}

actuator_sim:
  ros__parameters:
    plant: vrths
    transfer_system: {trial: 1, seed: 1}
    specimen: {mass_kg: 29.13, stiffness_n_per_m: 1190000.0, damping_n_s_per_m: 114.22086714782024}
    converters: {enabled: true}
    limits: {stroke_m: 0.1, force_n: 8900.0, velocity_m_s: 5.0}
    noise: {displacement_std_m: 1.6e-05, force_std_n: 2.18, seed: 1001}

recorder:
  ros__parameters: {storage: mcap}
