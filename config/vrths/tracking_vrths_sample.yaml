# The vRTHS benchmark's transfer system (servo-valve, actuator, specimen as states) in a
# tracking test through the node graph at its controller rate, with the benchmark's sample
# controller (lead feedforward, PI feedback on the measured displacement), sensor noise and
# 18-bit converters:
#   rths run config/vrths/tracking_vrths_sample.yaml --out runs/vrths_tracking
/**:
  ros__parameters:
    loop_rate_hz: 4096.0
    # the benchmark's timing: measured at the end of each hold, the force held back one
    # sample, J1-J9 read at the ticks (docs/methods.md, Sampling)
    sampling: end_of_hold

substructure:
  ros__parameters:
    signal: {source: blwn, bandwidth_hz: 20.0, peak_m: 0.002, duration_s: 10.0, seed: 1}

compensator:
  ros__parameters: {type: sample}

actuator_sim:
  ros__parameters:
    plant: vrths
    specimen: {mass_kg: 29.13, stiffness_n_per_m: 1190000.0, damping_n_s_per_m: 114.2208}
    converters: {enabled: true}
    limits: {stroke_m: 0.1, force_n: 8900.0, velocity_m_s: 5.0}
    noise: {displacement_std_m: 1.6e-05, force_std_n: 2.18, seed: 7}

recorder:
  ros__parameters: {storage: mcap}
