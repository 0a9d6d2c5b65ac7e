"""The paper's frame (Section 6.1, Fig. 8) as an OpenSees model: the numerical substructure.

The same frame as config/frames/paper_frame.yaml, in OpenSees's own terms (SI units): the
left column is the experimental substructure and is not modelled; the right column and the
beam are elastic beam-columns with consistent mass, four and six elements; the beam's end at
the upper-left joint is released (a node of its own tied to the joint in translation); the
floor is a rigid diaphragm (every beam node tied to the interface's sway); the removed column's
axial stiffness is kept as a rigid vertical support at the interface node.

Built with ``rths.part == 'reference'`` it is the whole frame instead: the test bed modelled at
the interface (its mass on the node, its spring, and a dashpot for its stiffness's Rayleigh
damping and its own), its force read as the spring's.

Two numbers come from rths's solution of the frame file (``load_frame(...).partition()``): the
slab's mass per length, which puts the whole frame's first mode at 0.480 Hz, and the Rayleigh
coefficients for 5 % in the first two modes of the frame with the test bed. The numerical
substructure's damping is that Rayleigh damping of the frame with the test bed, less the test
bed's own: hence the dashpot at the interface for the part that belongs to the bed's mass and
stiffness.
"""

FT, INCH, LB = 0.3048, 0.0254, 0.45359237
KSI = 6.894757293168e6
E = 29000.0 * KSI
COLUMN = {'area': 5.57 * INCH**2, 'inertia': 130.0 * INCH**4, 'mass': 19.0 * LB / FT}  # W12x19
BEAM = {'area': 6.48 * INCH**2, 'inertia': 156.0 * INCH**4, 'mass': 22.0 * LB / FT}  # W12x22
HEIGHT, SPAN = 10.0 * FT, 15.0 * FT
SLAB_MASS_PER_LENGTH = 86023.12961383942  # kg/m, horizontal only
A0, A1 = 0.3094391810238892, 0.0002689621795837617  # C = A0 M + A1 K, with the test bed
BED = {'mass_kg': 580.0, 'stiffness_n_per_m': 1403000.0, 'damping_n_s_per_m': 0.0}

INTERFACE, TOP_RIGHT, BASE_RIGHT, RELEASED, GROUND = 1, 2, 3, 4, 5


def _member(ops, first_tag, start, end, xy0, xy1, elements, section):
    """``elements`` elastic beam-columns from node ``start`` to node ``end``."""
    nodes = [start]
    for i in range(1, elements):
        tag = first_tag + i
        ops.node(tag, *(a + (b - a) * i / elements for a, b in zip(xy0, xy1, strict=True)))
        nodes.append(tag)
    nodes.append(end)
    for i in range(elements):
        ops.element(
            'elasticBeamColumn', first_tag + i, nodes[i], nodes[i + 1],
            section['area'], E, section['inertia'], 1, '-mass', section['mass'], '-cMass',
        )  # fmt: skip
    return nodes


def build(ops, rths):
    """The numerical substructure; its interface is the sway at the upper-left joint."""
    ops.model('basic', '-ndm', 2, '-ndf', 3)
    ops.node(INTERFACE, 0.0, HEIGHT)
    ops.node(TOP_RIGHT, SPAN, HEIGHT)
    ops.node(BASE_RIGHT, SPAN, 0.0)
    ops.node(RELEASED, 0.0, HEIGHT)  # the beam's own end at the pinned joint
    ops.fix(BASE_RIGHT, 1, 1, 1)
    ops.fix(INTERFACE, 0, 1, 1)  # the removed column's axial support; no rotation left there
    ops.geomTransf('Linear', 1)
    _member(ops, 100, BASE_RIGHT, TOP_RIGHT, (SPAN, 0.0), (SPAN, HEIGHT), 4, COLUMN)
    beam = _member(ops, 200, RELEASED, TOP_RIGHT, (0.0, HEIGHT), (SPAN, HEIGHT), 6, BEAM)
    ops.equalDOF(INTERFACE, RELEASED, 1, 2)  # pinned: translations shared, rotation free
    for node in beam[1:]:
        ops.equalDOF(INTERFACE, node, 1)  # the rigid diaphragm
    # the slab on the diaphragm, and in the reference the test bed's mass (ops.mass sets a
    # node's mass, it does not add to it)
    bed_mass = BED['mass_kg'] if rths.part == 'reference' else 0.0
    ops.mass(INTERFACE, SLAB_MASS_PER_LENGTH * SPAN + bed_mass, 0.0, 0.0)
    ops.rayleigh(A0, A1, 0.0, 0.0)
    ops.node(GROUND, 0.0, HEIGHT)
    ops.fix(GROUND, 1, 1, 1)
    if rths.part == 'reference':  # the whole frame: the test bed modelled at the interface
        ops.uniaxialMaterial('Elastic', 2, BED['stiffness_n_per_m'])
        ops.element('zeroLength', 901, GROUND, INTERFACE, '-mat', 2, '-dir', 1)
        rths.specimen_force(element=901, response=('basicForce',))
        # the Rayleigh damping of the bed's stiffness, and its own (its mass has alphaM)
        bed_damping = A1 * BED['stiffness_n_per_m'] + BED['damping_n_s_per_m']
    else:  # the Rayleigh damping of the test bed's mass and stiffness, kept numerically
        bed_damping = A0 * BED['mass_kg'] + A1 * BED['stiffness_n_per_m'] - BED['damping_n_s_per_m']
    ops.uniaxialMaterial('Viscous', 1, bed_damping, 1.0)
    ops.element('zeroLength', 900, GROUND, INTERFACE, '-mat', 1, '-dir', 1)
    rths.interface(node=INTERFACE, dof=1)
    rths.ground(direction=1)
    rths.test_bed(**BED)
    # when OpenSees steps it (structure.integrator: opensees): Newmark average acceleration,
    # one linear solve per step
    rths.analysis(integrator=('Newmark', 0.5, 0.25), algorithm=('Linear',), iterations=1)
    # the right column's base shear (its base element's force, global x at its first node)
    # against the storey's drift, recorded at every step when OpenSees steps the model
    rths.record('drift_m', node=TOP_RIGHT, dof=1)
    rths.record('base_shear_n', element=100, response=('force',), component=0, against='drift_m')
