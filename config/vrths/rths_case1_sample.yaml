# The vRTHS benchmark through the node graph: case 1 of the partitioned three-storey frame,
# El Centro x 0.4, the benchmark's transfer system (nominal trial), sensor noise and 18-bit
# converters at 4096 Hz, and the benchmark's sample controller. The analysis (analysis.json)
# holds J1-J9 (vrths_criteria) beside the tracking metrics:
#   rths run config/vrths/rths_case1_sample.yaml --out runs/vrths_case1
# `rths benchmark vrths --graph` writes one such file per trial.
/**:
  ros__parameters:
    loop_rate_hz: 4096.0
    # the benchmark's timing: measured at the end of each hold, the force held back one
    # sample, J1-J9 read at the ticks (docs/methods.md, Sampling)
    sampling: end_of_hold

substructure:
  ros__parameters:
    mode: partitioned
    partitioned:
      case_file: case_1.yaml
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
