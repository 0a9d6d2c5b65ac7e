# The ARX model of the simulated actuator (Model #2 plant, 1 um displacement noise, tick
# sampling), Steiglitz-McBride orders chosen
# by BIC with: rths identify config/identify_model2.yaml --out config/models/model2_identified.yaml
# (the campaign is seeded, so the command rebuilds this file). The RTHS FIR configs design from it.
plant:
  type: arx
  name: identified
  fs: 1024.0
  a:
  - 1.0
  - -3.6723569548980524
  - 5.085096356679158
  - -3.148124080765995
  - 0.7356765689899255
  b:
  - -7.5279308224168145e-06
  - 4.542572484094473e-05
  - 8.552099033479936e-05
  - 0.00016846995405114484
identified:
  na: 4
  nb: 4
  poles:
  - - 0.9609252018500549
    - 0.07421483019716785
  - - 0.9609252018500549
    - -0.07421483019716785
  - - 0.8752532755989717
    - 0.16103184020936337
  - - 0.8752532755989717
    - -0.16103184020936337
  zeros:
  - - 7.845814758601904
    - 0.0
  - - -0.9057619038354279
    - 1.4254769735954713
  - - -0.9057619038354279
    - -1.4254769735954713
  unit_circle_tolerance: 1.0e-06
  b_plus:
  - 1.0
  b_minus:
  - -7.5279308224168145e-06
  - 4.5425724840944705e-05
  - 8.552099033479936e-05
  - 0.0001684699540511448
  unstable_zeros:
  - - 7.845814758601904
    - 0.0
  - - -0.9057619038354279
    - 1.4254769735954713
  - - -0.9057619038354279
    - -1.4254769735954713
  fit:
    validation_fit_percent: 99.88714328120406
    max_magnitude_error_percent_0_30hz_vs_measured: 1.6474360805416755
    max_phase_error_deg_0_30hz_vs_measured: 0.9461985711708013
  histogram:
  - na: 4
    nb: 4
    count: 55
  - na: 4
    nb: 5
    count: 9
  - na: 5
    nb: 3
    count: 7
  - na: 6
    nb: 3
    count: 1
  criterion: simulation
  continuous_fits:
    3_poles:
      poles:
      - - -35.23430882373271
        - 88.83115865641616
      - - -35.23430882373271
        - -88.83115865641616
      - - -116.09376146046158
        - 0.0
      K: 1146634.4288500622
      dc_gain: 1.0815078669019722
      rms_error: 0.0505536870181448
    4_poles:
      poles:
      - - -38.39528462165939
        - 78.96603335804626
      - - -38.39528462165939
        - -78.96603335804626
      - - -119.62264267980358
        - 185.56813835879086
      - - -119.62264267980358
        - -185.56813835879086
      K: 376210443.3758488
      dc_gain: 1.0010478908784126
      rms_error: 0.004294487091004585
  sampling: tick
  excited_band_hz:
  - 0.0
  - 128.0
  zero_support:
  - zero:
    - 7.845814758601904
    - 0.0
    magnitude: 7.845814758601904
    frequency_hz: 0.0
    part: B-*
    in_excited_band: true
  - zero:
    - -0.9057619038354279
    - 1.4254769735954713
    magnitude: 1.6889017818364935
    frequency_hz: 348.25179907832234
    part: B-*
    in_excited_band: false
  - zero:
    - -0.9057619038354279
    - -1.4254769735954713
    magnitude: 1.6889017818364935
    frequency_hz: 348.25179907832234
    part: B-*
    in_excited_band: false
  seconds: 62.8559433370001
