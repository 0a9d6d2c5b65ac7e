# Characterisation of the vRTHS benchmark's transfer system at its controller rate (4096 Hz),
# in process: BLWN identification tests (0-64 and 0-128 Hz), the benchmark's sensor noise and
# converters, ARX models up to order 6 (the physical model is fifth order; orders up to 10 pick
# the same winners) refined by Steiglitz-McBride (the plain least squares is biased by sensor
# noise at 4096 Hz far above the excited band: 17 unstable zeros, 6.6 % off the plant), chosen
# by BIC. The FIR and the model-inverting baselines are then designed from the identified model,
# not from the plant's equations:
#   rths identify config/vrths/identify_vrths.yaml --out runs/vrths/model.yaml
/**:
  ros__parameters:
    loop_rate_hz: 4096.0
    # the benchmark's timing: measured at the end of each hold, the force held back one
    # sample, J1-J9 read at the ticks (docs/methods.md, Sampling)
    sampling: end_of_hold

actuator_sim:
  ros__parameters:
    plant: vrths
    specimen: {mass_kg: 29.13, stiffness_n_per_m: 1190000.0, damping_n_s_per_m: 114.2208}
    converters: {enabled: true}
    limits: {stroke_m: 0.1, force_n: 8900.0, velocity_m_s: 5.0}
    noise: {displacement_std_m: 1.6e-05, force_std_n: 2.18, seed: 500}

compensator:
  ros__parameters:
    type: none

rths:
  ros__parameters:
    identification:
      bandwidths_hz: [64.0, 128.0]
      peaks_m: [0.0005, 0.001, 0.002, 0.003, 0.004]
      duration_s: 10.0
      validation_sets: 24
      seed: 100
      max_na: 6
      max_nb: 6
      criterion: simulation
      estimator: steiglitz_mcbride
      fit_band_hz: [0.0, 100.0]
