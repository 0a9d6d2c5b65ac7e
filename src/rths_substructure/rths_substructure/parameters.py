"""The substructure node's parameters (no rclpy).

:mod:`rths_substructure.plans` builds the test they describe.
"""

from __future__ import annotations

from rths_msgs_py.params import EXPECTED_RECORDERS, LOOP_RATE, SAMPLING, ParameterSpec
from rths_msgs_py.runtime.realtime import REALTIME_PARAMETERS
from rths_msgs_py.status import STATUS_FILE
from rths_substructure.dynamics.integrators import INTEGRATORS

PARAMETERS: tuple[ParameterSpec, ...] = (
    LOOP_RATE,
    SAMPLING,  # the actuator's: recorded in the run description for the analysis
    ParameterSpec(
        name='mode',
        default='signal',
        description=(
            'signal: play a desired displacement; structure: RTHS of a frame; opensees: RTHS of '
            'an OpenSees model; partitioned: RTHS of a frame given by M, K, C (the vRTHS '
            'benchmark); marths: multi-axial RTHS of the maRTHS frame, two actuators through a '
            'coupler (the actuator: plant marths; the compensator: mimo.design_file or none).'
        ),
        read_only=True,
        choices=('signal', 'structure', 'opensees', 'partitioned', 'marths'),
    ),
    ParameterSpec(
        name='marths.structure_file',
        default='',
        description=(
            'maRTHS mode: the reference structure (config/marths/structure.yaml: its K, M, '
            'damping and joint table); the numerical substructure is it less the ideal bay.'
        ),
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='marths.setup_file',
        default='',
        description=(
            'maRTHS mode: the experimental setup (config/marths/setup.yaml: the coupler between '
            "the interface pose and the actuators' strokes); the actuator's own must match."
        ),
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='marths.ground_file',
        default='',
        description='maRTHS mode: ground acceleration CSV time_s,accel_m_per_s2.',
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='marths.ground_scale',
        default=0.4,
        description="maRTHS mode: scale of the record (the benchmark's 0.4).",
        read_only=True,
        min_value=0.0,
        max_value=100.0,
    ),
    ParameterSpec(
        name='partitioned.case_file',
        default='',
        description='Partitioned mode: the frame (M, K, C, experimental DOF, specimen; YAML).',
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='partitioned.ground_file',
        default='',
        description='Partitioned mode: ground acceleration CSV time_s,accel_m_per_s2.',
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='partitioned.ground_scale',
        default=0.4,
        description="Partitioned mode: scale of the record (the benchmark's 0.4).",
        read_only=True,
        min_value=0.0,
        max_value=100.0,
    ),
    ParameterSpec(
        name='partitioned.integrator',
        default='zoh',
        description=(
            "Partitioned mode: zoh: the benchmark's exact discretisation of M, K, C; opensees: "
            "OpenSees steps the case file's model (a .py case file; rths.part == 'numerical' "
            'builds it without its specimen) as its script declares.'
        ),
        read_only=True,
        choices=('zoh', 'opensees'),
    ),
    ParameterSpec(
        name='partitioned.specimen_stiffness_n_per_m',
        default=0.0,
        description=(
            "Partitioned mode: the reference's specimen stiffness (a perturbed trial's ke; its "
            "damping follows at the file's ratio); 0: the case file's."
        ),
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='structure.frame_file',
        default='',
        description='Frame file (YAML, e.g. config/frames/paper_frame.yaml) in structure mode.',
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='opensees.model',
        default='',
        description=(
            'OpenSees mode: the model script (an OpenSeesPy file defining build(ops, rths); '
            'e.g. config/opensees/paper_frame.py).'
        ),
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='opensees.reference',
        default='loop',
        description=(
            'OpenSees mode: loop: the reference is the loop with a perfect transfer system; '
            "model: the script's whole structure (rths.part == 'reference', the specimen "
            'modelled) stepped by OpenSees.'
        ),
        read_only=True,
        choices=('loop', 'model'),
    ),
    ParameterSpec(
        name='structure.integrator',
        default='cr',
        description=(
            'cr: Chen-Ricles; newmark: average acceleration (operator splitting); opensees (in '
            'opensees mode): OpenSees steps the model as its script declares.'
        ),
        read_only=True,
        choices=(*INTEGRATORS, 'opensees'),
    ),
    ParameterSpec(
        name='ground.source',
        default='file',
        description='file: a record (CSV time_s,accel_g or PEER .AT2); blwn: white noise.',
        read_only=True,
        choices=('file', 'blwn'),
    ),
    ParameterSpec(
        name='ground.file',
        default='',
        description='Ground-motion record when ground.source is file.',
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='ground.time_step_s',
        default=0.0,
        description='Record time step (s): required for a one-column CSV, checked otherwise.',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='ground.max_duration_s',
        default=0.0,
        description=(
            'Play only the first seconds of a record (0: the whole record; also in partitioned '
            'and maRTHS mode).'
        ),
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='ground.peak_g',
        default=0.033,
        description='Peak ground acceleration the motion is scaled to (g).',
        read_only=True,
        min_value=0.0,
        max_value=5.0,
    ),
    ParameterSpec(
        name='ground.bandwidth_hz',
        default=20.0,
        description='BLWN ground acceleration band 0..bandwidth (Hz).',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='ground.duration_s',
        default=20.0,
        description='BLWN ground acceleration duration (s).',
        read_only=True,
        min_value=0.0,
        max_value=86400.0,
    ),
    ParameterSpec(
        name='ground.seed',
        default=1,
        description='BLWN ground acceleration seed.',
        read_only=True,
        min_value=0,
    ),
    ParameterSpec(
        name='ground.taper_s',
        default=0.5,
        description='BLWN ground acceleration fade in and out (s).',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='signal.source',
        default='blwn',
        description='blwn: band-limited white noise; csv: a displacement file.',
        read_only=True,
        choices=('blwn', 'csv'),
    ),
    ParameterSpec(
        name='signal.bandwidth_hz',
        default=20.0,
        description='BLWN band 0..bandwidth in Hz (below Nyquist).',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='signal.peak_m',
        default=0.00508,
        description='BLWN peak displacement in m.',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='signal.duration_s',
        default=20.0,
        description='BLWN duration in s (beyond 1 h made in 60 s segments as it is played).',
        read_only=True,
        min_value=0.0,
        max_value=86400.0,
    ),
    ParameterSpec(
        name='signal.seed',
        default=1,
        description='BLWN random seed.',
        read_only=True,
        min_value=0,
    ),
    ParameterSpec(
        name='signal.taper_s',
        default=0.5,
        description='Raised-cosine fade in and out in s.',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='signal.csv_file',
        default='',
        description='CSV file (displacement in m, or time in s and displacement in m).',
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='signal.csv_scale',
        default=1.0,
        description='Factor applied to the CSV values (0.001 for a file in mm).',
        read_only=True,
    ),
    ParameterSpec(
        name='pacing',
        default='lockstep',
        description=(
            'lockstep: step k+1 as soon as step k is measured; realtime: also not before its '
            'wall-clock time k/rate (deadlines timed and counted).'
        ),
        read_only=True,
        choices=('lockstep', 'realtime'),
    ),
    ParameterSpec(
        name='realtime.max_consecutive_misses',
        default=20,
        description='Real-time pacing: stop the test after this many late steps in a row.',
        read_only=True,
        min_value=1,
    ),
    ParameterSpec(
        name='realtime.spin_margin_s',
        default=0.0,
        description=(
            'Real-time pacing: sleep until this long before a step is due, then spin on the '
            'clock (s; 0: sleep only).'
        ),
        read_only=True,
        min_value=0.0,
        max_value=0.01,
    ),
    *REALTIME_PARAMETERS,
    STATUS_FILE,
    ParameterSpec(
        name='realtime.diagnostics_period_s',
        default=1.0,
        description='Period of the loop timing published on /diagnostics (s).',
        read_only=True,
        min_value=0.05,
    ),
    EXPECTED_RECORDERS,
    ParameterSpec(
        name='measurement_timeout_s',
        default=2.0,
        description='Abort the test when a measurement is this late (s).',
        min_value=0.001,
    ),
    ParameterSpec(
        name='start_timeout_s',
        default=30.0,
        description='Give up when the other nodes have not connected after this long (s).',
        min_value=0.1,
    ),
)
