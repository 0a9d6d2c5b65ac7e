"""The vRTHS benchmark's building, partitioning case 1, as an OpenSees model (the whole structure).

The benchmark gives the three-storey frame condensed to its three floor DOFs (config/vrths/
case_1.yaml, from Case_1.mat; SOURCE.md there): mass, stiffness and damping matrices. Here they
are OpenSees's own: three floor nodes with their masses, and for each stiffness and damping
entry a spring and a dashpot between the floors it couples (``-K_ij`` and ``-C_ij``) or from
the floor to the ground (the row's sum), so that OpenSees assembles exactly the benchmark's
matrices. The first floor is the experimental DOF, its specimen the benchmark's.

rths reads it as ``partitioned.case_file`` (the whole structure, specimen included, as the
case files give it; rths takes the specimen out for the numerical substructure).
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


def build(ops, rths):
    """The whole three-storey structure, floors 1-3 as nodes 1-3."""
    ops.model('basic', '-ndm', 1, '-ndf', 1)
    ops.node(GROUND, 0.0)
    ops.fix(GROUND, 1)
    for floor, mass in enumerate(M_KG, start=1):
        ops.node(floor, 0.0, '-mass', mass)
    _links(ops, K_N_PER_M, 1, 1, 'spring')
    _links(ops, C_N_S_PER_M, 101, 101, 'dashpot')
    rths.interface(node=1, dof=1)
    rths.ground(direction=1)
    rths.test_bed(**SPECIMEN)
