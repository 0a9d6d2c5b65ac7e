# vRTHS benchmark, partitioning case 2 (Silva et al., MSSP 2020; benchmark package
# Building cases/Case_2.mat): 3-DOF condensed three-storey frame, SI units.
# Modal damping 0.04 in every mode. See SOURCE.md.
M_kg:
- [1100.0, 0.0, 0.0]
- [0.0, 1100.0, 0.0]
- [0.0, 0.0, 1100.0]
K_n_per_m:
- [26054883.879603837, -23133938.877108198, 5937035.463339146]
- [-23133938.877108198, 32560774.186380334, -14419970.777236981]
- [5937035.463339146, -14419970.777236985, 9267275.506224312]
C_n_s_per_m:
- [11817.42262041908, -6606.215423308698, 369.6755622296918]
- [-6606.215423308699, 12538.57756973086, -5327.047373791856]
- [369.6755622296924, -5327.047373791856, 6060.319809850064]
experimental_dof: 0
specimen: {mass_kg: 29.13, stiffness_n_per_m: 1190000.0, damping_ratio: 0.0097}
