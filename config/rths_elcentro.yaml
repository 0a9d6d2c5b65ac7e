# RTHS of the paper's frame (Section 6) under El Centro 1940 NS scaled to 0.033 g, without
# compensation. The left column is the experimental substructure (the simulated actuator with
# the 580 kg / 1403 kN/m test bed); the rest of the frame is integrated by the Chen-Ricles
# algorithm at 1024 Hz. Twins: rths_elcentro_fir.yaml (FIR compensator), rths_blwn*.yaml.
/**:
  ros__parameters:
    loop_rate_hz: 1024.0

substructure:
  ros__parameters:
    mode: structure
    structure:
      frame_file: frames/paper_frame.yaml
      integrator: cr
    ground:
      source: file
      file: ../data/ground_motions/elcentro_ns.csv
      peak_g: 0.033
    measurement_timeout_s: 2.0

compensator:
  ros__parameters:
    type: none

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
