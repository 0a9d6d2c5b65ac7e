"""The paper's frame (paper_frame.py) with a right column that yields: Steel02 fibre sections.

The numerical substructure of paper_frame.py with its right column as force-based beam-columns
of W12x19 fibre sections (flanges and web, A992 steel: Steel02 with a yield stress of 50 ksi and
1 % hardening), five Gauss-Lobatto points each. The beam, the slab, the ties and the damping
are paper_frame.py's (its Rayleigh stiffness part on the initial stiffness: the column's
yielding adds no damping). OpenSees steps it (``structure.integrator: opensees``): Newmark
average acceleration, three Newton iterations a step. Built with ``rths.part == 'reference'`` it
is the whole frame, the test bed modelled as in paper_frame.py.
"""

from pathlib import Path
import runpy

LINEAR = runpy.run_path(str(Path(__file__).with_name('paper_frame.py')))
FT, INCH, E = LINEAR['FT'], LINEAR['INCH'], LINEAR['E']
HEIGHT, SPAN = LINEAR['HEIGHT'], LINEAR['SPAN']
INTERFACE, TOP_RIGHT, BASE_RIGHT = LINEAR['INTERFACE'], LINEAR['TOP_RIGHT'], LINEAR['BASE_RIGHT']
RELEASED, GROUND = LINEAR['RELEASED'], LINEAR['GROUND']
FY = 50.0 * LINEAR['KSI']  # A992
W12X19 = {'d': 12.2 * INCH, 'bf': 4.01 * INCH, 'tf': 0.350 * INCH, 'tw': 0.235 * INCH}
COLUMN_SECTION, STEEL = 1, 2


def _fibre_column(ops):
    """The W12x19 as fibres: two flanges and the web, bending about the strong axis."""
    ops.uniaxialMaterial('Steel02', STEEL, FY, E, 0.01, 20.0, 0.925, 0.15)
    d, bf, tf, tw = W12X19['d'], W12X19['bf'], W12X19['tf'], W12X19['tw']
    ops.section('Fiber', COLUMN_SECTION)
    ops.patch('rect', STEEL, 8, 1, d / 2 - tf, -bf / 2, d / 2, bf / 2)
    ops.patch('rect', STEEL, 8, 1, -d / 2, -bf / 2, -d / 2 + tf, bf / 2)
    ops.patch('rect', STEEL, 16, 1, -d / 2 + tf, -tw / 2, d / 2 - tf, tw / 2)
    ops.beamIntegration('Lobatto', 1, COLUMN_SECTION, 5)


def build(ops, rths):
    """paper_frame.py's numerical substructure with the fibre right column."""
    ops.model('basic', '-ndm', 2, '-ndf', 3)
    ops.node(INTERFACE, 0.0, HEIGHT)
    ops.node(TOP_RIGHT, SPAN, HEIGHT)
    ops.node(BASE_RIGHT, SPAN, 0.0)
    ops.node(RELEASED, 0.0, HEIGHT)
    ops.fix(BASE_RIGHT, 1, 1, 1)
    ops.fix(INTERFACE, 0, 1, 1)
    ops.geomTransf('Linear', 1)
    _fibre_column(ops)
    nodes = [BASE_RIGHT]
    for i in range(1, 4):
        ops.node(100 + i, SPAN, HEIGHT * i / 4)
        nodes.append(100 + i)
    nodes.append(TOP_RIGHT)
    for i in range(4):
        ops.element(
            'forceBeamColumn', 100 + i, nodes[i], nodes[i + 1], 1, 1,
            '-mass', LINEAR['COLUMN']['mass'], '-cMass',
        )  # fmt: skip
    beam = LINEAR['_member'](
        ops, 200, RELEASED, TOP_RIGHT, (0.0, HEIGHT), (SPAN, HEIGHT), 6, LINEAR['BEAM']
    )
    ops.equalDOF(INTERFACE, RELEASED, 1, 2)
    for node in beam[1:]:
        ops.equalDOF(INTERFACE, node, 1)
    bed = LINEAR['BED']
    bed_mass = bed['mass_kg'] if rths.part == 'reference' else 0.0
    ops.mass(INTERFACE, LINEAR['SLAB_MASS_PER_LENGTH'] * SPAN + bed_mass, 0.0, 0.0)
    ops.rayleigh(LINEAR['A0'], 0.0, LINEAR['A1'], 0.0)
    ops.node(GROUND, 0.0, HEIGHT)
    ops.fix(GROUND, 1, 1, 1)
    a0, a1 = LINEAR['A0'], LINEAR['A1']
    if rths.part == 'reference':  # the whole frame, the test bed modelled (paper_frame.py)
        ops.uniaxialMaterial('Elastic', 3, bed['stiffness_n_per_m'])
        ops.element('zeroLength', 901, GROUND, INTERFACE, '-mat', 3, '-dir', 1)
        rths.specimen_force(element=901, response=('basicForce',))
        bed_damping = a1 * bed['stiffness_n_per_m'] + bed['damping_n_s_per_m']
    else:
        bed_damping = a0 * bed['mass_kg'] + a1 * bed['stiffness_n_per_m'] - bed['damping_n_s_per_m']
    ops.uniaxialMaterial('Viscous', 1, bed_damping, 1.0)
    ops.element('zeroLength', 900, GROUND, INTERFACE, '-mat', 1, '-dir', 1)
    rths.interface(node=INTERFACE, dof=1)
    rths.ground(direction=1)
    rths.test_bed(**bed)
    rths.analysis(integrator=('Newmark', 0.5, 0.25), algorithm=('Newton',), iterations=3)
    # the right column's hysteresis: its base shear against the storey's drift
    rths.record('drift_m', node=TOP_RIGHT, dof=1)
    rths.record('base_shear_n', element=100, response=('force',), component=0, against='drift_m')
