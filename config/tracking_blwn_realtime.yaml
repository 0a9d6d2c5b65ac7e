# The standard actuator-tracking test (paper, Section 5 and Table 4) in real-time pacing:
# BLWN 0-20 Hz, 0.2 in (5.08 mm) peak, 20 s, no compensation, Model #1, 1024 Hz.
# A standard ROS 2 parameters file: each node reads it with --ros-args --params-file.
/**:
  ros__parameters:
    loop_rate_hz: 1024.0
    realtime:                    # every loop process (docs/performance.md, Real-time settings)
      scheduling: fifo           # the loop thread at SCHED_FIFO (root or CAP_SYS_NICE)
      priority: 80
      lock_memory: true          # mlockall: no page fault in the loop
      cpu_latency_us: 0          # idle CPUs poll while the loop runs: no wake-up from a halt

substructure:
  ros__parameters:
    mode: signal
    pacing: realtime             # paced by the wall clock at loop_rate_hz, every step timed
    realtime:
      max_consecutive_misses: 1000000   # measure; a lab sets a small number to stop early
    signal:
      source: blwn
      bandwidth_hz: 20.0
      peak_m: 0.00508
      duration_s: 20.0
      seed: 1
    measurement_timeout_s: 2.0

compensator:
  ros__parameters:
    type: none

actuator_sim:
  ros__parameters:
    plant: model1
    specimen:
      mass_kg: 580.0
      stiffness_n_per_m: 1403000.0
      damping_n_s_per_m: 0.0

recorder:
  ros__parameters:
    storage: mcap
