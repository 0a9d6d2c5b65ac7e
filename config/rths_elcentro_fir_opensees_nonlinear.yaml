# The paper's frame with a right column that yields (opensees/paper_frame_nonlinear.py:
# Steel02 fibre sections), stepped by OpenSees (Newmark, three Newton iterations a step),
# under El Centro 1940 NS at 0.15 g (the column's base shear saturates near 95 kN, 2.2 % drift),
# with the FIR compensator of rths_elcentro_fir.yaml; the reference is the whole frame with the
# test bed modelled, stepped by OpenSees.
/**:
  ros__parameters:
    loop_rate_hz: 1024.0

substructure:
  ros__parameters:
    mode: opensees
    opensees:
      model: opensees/paper_frame_nonlinear.py
      reference: model  # the reference: the whole yielding frame with the test bed, by OpenSees
    structure:
      integrator: opensees
    ground:
      source: file
      file: ../data/ground_motions/elcentro_ns.csv
      peak_g: 0.15
    measurement_timeout_s: 2.0

compensator:
  ros__parameters:
    # The paper's FIR compensator (Eqs. 6-14): LS, n = 200, f_c = 32 Hz, designed at start-up
    # from the identified model of the simulated actuator; epsilon 0.005 bounds the passband
    # magnitude error (the RMS error at the frame's 0.48 Hz) at 0.5 %, the paper's figure.
    type: fir
    model_file: models/model2_identified.yaml
    scheme: ls
    n_taps: 200
    fc_hz: 32.0
    epsilon: 0.005
    # The paper's design is unbounded: its gain |G| reaches 7.6e4 (at 402 Hz, far above the
    # frame's band), which the node's default gain_limit (1000) refuses. Raised on purpose to
    # reproduce the paper; a lab's test would set max_gain: 1000 instead (docs/methods.md).
    gain_limit: 80000.0

actuator_sim:
  ros__parameters:
    plant: model2
    specimen:
      mass_kg: 580.0
      stiffness_n_per_m: 1403000.0
      damping_n_s_per_m: 0.0

recorder:
  ros__parameters:
    storage: mcap
