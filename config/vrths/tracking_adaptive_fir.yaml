# The adaptive FIR on a specimen that softens: the vRTHS benchmark's transfer system (its
# dynamics change with the specimen) at 1024 Hz, the specimen's stiffness stepping from 1 to
# 0.6 times nominal at t = 10 s, BLWN 0-20 Hz. The FIR (LS, n = 200, fc = 32 Hz) starts on the
# exact nominal plant (transfer_system_1024_tick.yaml: rths benchmark vrths --write-plants
# --trials 1 --rate 1024 --sampling tick); every second the compensator node re-identifies the
# plant from the last 2 s of its commands and measurements and switches to the redesign when
# the new model explains the held-out data better (docs/methods.md, The adaptive FIR):
#   rths run config/vrths/tracking_adaptive_fir.yaml --out runs/adaptive_fir
/**:
  ros__parameters:
    loop_rate_hz: 1024.0
    sampling: tick

substructure:
  ros__parameters:
    signal: {source: blwn, bandwidth_hz: 20.0, peak_m: 0.002, duration_s: 20.0, seed: 1}
    # lock-step: the loop waits for a redesign at its switching step (a failed solve took
    # 1.4 s here, longer on a loaded machine), so both watchdogs allow 30 s
    measurement_timeout_s: 30.0

compensator:
  ros__parameters:
    type: fir
    model_file: transfer_system_1024_tick.yaml
    scheme: ls
    n_taps: 200
    fc_hz: 32.0
    epsilon: 0.01
    adapt_interval_s: 1.0
    adapt_window_s: 2.0
    adapt_apply_s: 0.5
    # The exact ZOH plant's inverse A*/B+* reaches 2.6e5 near Nyquist: the guard is set above
    # that, and a redesign above it is refused (a gain-bounded FIR, max_gain, takes 4-20 s to
    # design here: docs/methods.md, The adaptive FIR).
    gain_limit: 500000.0

actuator_sim:
  ros__parameters:
    plant: vrths
    specimen:
      mass_kg: 29.13
      stiffness_n_per_m: 1190000.0
      damping_n_s_per_m: 114.2208
      schedule: {times_s: [0.0, 10.0], factors: [1.0, 0.6]}
    noise: {displacement_std_m: 1.0e-06, force_std_n: 0.1, seed: 7}
    command_timeout_s: 30.0

recorder:
  ros__parameters: {storage: mcap}
