# Plant characterisation (paper, Section 4) on the simulated actuator with Model #2:
# 10 BLWN identification tests (0-64 and 0-128 Hz, peaks 0.1, 0.2, 0.5, 1, 1.5 in), 72
# validation tests, 20 s each at 1024 Hz, small displacement-sensor noise (1 um rms);
# models of orders na, nb = 1..8 fitted by Steiglitz-McBride (ARX refined to the output-error
# fit) and chosen by BIC; 3- and 4-pole continuous fits. The paper's 841 plain ARX fits (max
# orders 29, estimator arx) find six unstable zeros at 45-139 Hz that the plant does not have;
# this one the plant's structure (docs/methods.md, Zeros the data support).
#   rths identify config/identify_model2.yaml --out runs/identify/model2.yaml
/**:
  ros__parameters:
    loop_rate_hz: 1024.0

actuator_sim:
  ros__parameters:
    plant: model2
    noise:
      displacement_std_m: 1.0e-6
      force_std_n: 10.0
      seed: 500

compensator:
  ros__parameters:
    type: none

rths:
  ros__parameters:
    identification:
      bandwidths_hz: [64.0, 128.0]
      peaks_m: [0.00254, 0.00508, 0.0127, 0.0254, 0.0381]
      duration_s: 20.0
      validation_sets: 72
      seed: 100
      max_na: 8
      max_nb: 8
      criterion: simulation
      estimator: steiglitz_mcbride
      fit_band_hz: [0.0, 100.0]
