"""The vRTHS benchmark's building, partitioning case 1, as an OpenSees model (the whole structure).

The benchmark gives the three-storey frame condensed to its three floor DOFs (config/vrths/
case_1.yaml, from Case_1.mat; SOURCE.md there): mass, stiffness and damping matrices. Here they
are OpenSees's own: three floor nodes with their masses, and for each stiffness and damping
entry a spring and a dashpot between the floors it couples (``-K_ij`` and ``-C_ij``) or from
the floor to the ground (the row's sum), so that OpenSees assembles exactly the benchmark's
matrices. The first floor is the experimental DOF, its specimen the benchmark's.

rths reads it as ``partitioned.case_file``: the whole structure, specimen included, as the
case files give it (``rths.part == 'reference'``), from which rths takes the specimen out for
the numerical substructure. With ``partitioned.integrator: opensees`` OpenSees steps the
numerical substructure itself: the script builds it when ``rths.part == 'numerical'``, the
specimen's mass, stiffness and damping taken off the first floor (its link to the ground), and
declares the analysis, Newmark's average acceleration with one linear solve a step.
"""

import math

M_KG = (1000.0, 1000.0, 1000.0)
K_N_PER_M = (
    (26054883.879603837, -23133938.877108198, 5937035.463339146),
    (-23133938.877108198, 32560774.186380334, -14419970.777236981),
    (5937035.463339146, -14419970.777236985, 9267275.506224312),
)
C_N_S_PER_M = (
    (14084.275745299876, -7873.031460913151, 440.4514988426247),
    (-7873.031460913151, 14943.622937895665, -6348.672096305331),
    (440.45149884262497, -6348.672096305332, 7223.101316804461),
)
ME, KE, ZETA = 29.13, 1190000.0, 0.0097  # the specimen: kg, N/m, damping ratio
SPECIMEN = {
    'mass_kg': ME,
    'stiffness_n_per_m': KE,
    'damping_n_s_per_m': 2.0 * ZETA * math.sqrt(KE * ME),
}
GROUND = 10


def _links(ops, matrix, first_material, first_element, kind):
    """Springs (``Elastic``) or dashpots (``Viscous``) whose assembly is ``matrix``."""
    n, tag = len(matrix), 0
    for i in range(n):
        for j in range(i, n):
            # a floor-to-floor link carries -K_ij; a floor-to-ground link the row's sum
            value = sum(matrix[i]) if i == j else -0.5 * (matrix[i][j] + matrix[j][i])
            material, element = first_material + tag, first_element + tag
            if kind == 'spring':
                ops.uniaxialMaterial('Elastic', material, value)
            else:
                ops.uniaxialMaterial('Viscous', material, value, 1.0)
            ops.element(
                'zeroLength', element, GROUND if i == j else i + 1, j + 1,
                '-mat', material, '-dir', 1,
            )  # fmt: skip
            tag += 1


def _less_specimen(matrix, value):
    """``matrix`` with ``value`` taken off its first diagonal entry (the experimental DOF)."""
    rows = [list(row) for row in matrix]
    rows[0][0] -= value
    return rows


def build(ops, rths):
    """The three-storey structure, floors 1-3 as nodes 1-3: whole, or without the specimen."""
    whole = rths.part == 'reference'
    masses = list(M_KG)
    stiffness, damping = K_N_PER_M, C_N_S_PER_M
    if not whole:  # the numerical substructure: M - ME, K - KE, C - CE
        masses[0] -= SPECIMEN['mass_kg']
        stiffness = _less_specimen(K_N_PER_M, SPECIMEN['stiffness_n_per_m'])
        damping = _less_specimen(C_N_S_PER_M, SPECIMEN['damping_n_s_per_m'])
    ops.model('basic', '-ndm', 1, '-ndf', 1)
    ops.node(GROUND, 0.0)
    ops.fix(GROUND, 1)
    for floor, mass in enumerate(masses, start=1):
        ops.node(floor, 0.0, '-mass', mass)
    _links(ops, stiffness, 1, 1, 'spring')
    _links(ops, damping, 101, 101, 'dashpot')
    rths.interface(node=1, dof=1)
    rths.ground(direction=1)
    rths.test_bed(**SPECIMEN)
    rths.analysis(integrator=('Newmark', 0.5, 0.25))
