# vRTHS benchmark, partitioning case 3 (Silva et al., MSSP 2020; benchmark package
# Building cases/Case_3.mat): 3-DOF condensed three-storey frame, SI units.
# Modal damping 0.03 in every mode. See SOURCE.md.
M_kg:
- [1300.0, 0.0, 0.0]
- [0.0, 1300.0, 0.0]
- [0.0, 0.0, 1300.0]
K_n_per_m:
- [26054883.879603837, -23133938.877108198, 5937035.463339146]
- [-23133938.877108198, 32560774.186380334, -14419970.777236981]
- [5937035.463339146, -14419970.777236985, 9267275.506224312]
C_n_s_per_m:
- [9635.014363361863, -5386.025774196529, 301.43864014406876]
- [-5386.025774196528, 10223.006811768844, -4343.084702116766]
- [301.4386401440686, -4343.084702116764, 4941.298824869293]
experimental_dof: 0
specimen: {mass_kg: 29.13, stiffness_n_per_m: 1190000.0, damping_ratio: 0.0097}
