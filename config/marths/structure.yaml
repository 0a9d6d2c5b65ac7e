# The maRTHS benchmark's reference structure (the facts sheet's 2.1-2.2; SOURCE.md): the
# SAP2000 export's K and lumped M, Rayleigh damping of 5 % at 13.493 and 165.125 rad/s (the
# package's modal periods), the equations named by the joint table, the ground moving every
# floor's translation. A lab's own structure is a file like this one, with `damping: {file:
# C.csv}` for its own damping matrix.
structure:
  stiffness: reference_K.csv
  mass: reference_M.csv
  damping:
    rayleigh: {omega_i_rad_s: 13.493, omega_j_rad_s: 165.125, zeta: 0.05}
  joints: joint_dofs.csv
  ground: Ux
