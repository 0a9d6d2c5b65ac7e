plant:
  type: arx
  name: identified
  fs: 1024.0
  a:
  - 1.0
  - -4.401561274608828
  - 7.934040624491294
  - -7.304733553599409
  - 3.428455527449647
  - -0.6556744413480312
  b:
  - 5.147086172274662e-06
  - 0.00012348307404952408
  - 0.00029102841544581537
  - 0.00010729812181153875
  - 3.884926935704414e-06
  - 2.1094237467877974e-15
  delay_steps: 1
identified:
  na: 5
  nb: 6
  poles:
  - - 0.9092169333908735
    - 0.3972578778241827
  - - 0.9092169333908735
    - -0.3972578778241827
  - - 0.9540113035977033
    - 0.0
  - - 0.8145580521146918
    - 0.18602422384072748
  - - 0.8145580521146918
    - -0.18602422384072748
  zeros:
  - - -21.39335371689218
    - 0.0
  - - -2.1533766913895223
    - 0.0
  - - -0.40353825899955076
    - 0.0
  - - -0.040601101304396606
    - 0.0
  - - -5.429764351641059e-10
    - 0.0
  unit_circle_tolerance: 1.0e-06
  b_plus:
  - 1.0
  - 0.4441393608469238
  - 0.0163840979749978
  - 8.896178980901073e-12
  b_minus:
  - 5.147086172274662e-06
  - 0.00012119705048674605
  - 0.00023711570454196774
  unstable_zeros:
  - - -21.39335371689218
    - 0.0
  - - -2.1533766913895223
    - 0.0
  sampling: tick
  source: vRTHS transfer system, trial 1 (seed 1)
  drawn:
    a3: 3.3
    b1: 425.0
    b2: 99976.0
    ke: 1190000.0
    ce: 114.22086714782024
  continuous_fits:
    3_poles:
      poles:
      - - -46.482682274377986
        - 0.0
      - - -113.85332880101852
        - 220.00718594324368
      - - -113.85332880101852
        - -220.00718594324368
      K: 2909654.513472938
      dc_gain: 1.0200565561980202
      rms_error: 0.011411229787359697
note: 'The vRTHS transfer system at its nominal specimen, exact ZOH at 1024 Hz, measured
  at the tick (rths benchmark vrths --write-plants --trials 1 --rate 1024 --sampling
  tick); identified.continuous_fits.3_poles: Eq. 1 fitted to its exact response over
  0-30 Hz (rths_compensator.identification.continuous_fit.fit_all_pole), for model_ff
  plant_model: identified.'
