# The paper's reference structure (Section 6.1, Fig. 8): a one-bay, one-story steel frame.
# Sections from the AISC Steel Construction Manual, Table 1-1 (W shapes), in the manual's units;
# rths converts everything to SI when it reads the file.
frame:
  units: imperial              # lengths ft, area in^2, inertia in^4, mass per length lb/ft, ksi
  elastic_modulus: 29000.0     # ksi (structural steel)
  nodes:                       # [x, y] in ft
    base_left: [0.0, 0.0]
    top_left: [0.0, 10.0]
    top_right: [15.0, 10.0]
    base_right: [15.0, 0.0]
  sections:
    W12x19: {area: 5.57, inertia: 130.0, mass_per_length: 19.0}   # A, Ix, weight
    W12x22: {area: 6.48, inertia: 156.0, mass_per_length: 22.0}
  members:
    left_column: {start: base_left, end: top_left, section: W12x19, elements: 4}
    # The upper-left joint is pinned: the beam's end is released there (its own rotation DOF).
    beam: {start: top_left, end: top_right, section: W12x22, elements: 6, releases: [start]}
    right_column: {start: base_right, end: top_right, section: W12x19, elements: 4}
  supports:
    base_left: fixed
    base_right: fixed
  slab:
    member: beam
    # The slab's mass acts in the frame's sway (horizontal); it is carried vertically by the
    # floor system outside this plane frame. Its value is solved for the first mode below.
    directions: horizontal
    # A concrete slab is rigid in its plane: the floor's nodes share one sway DOF (a rigid
    # diaphragm), so the slab does not ride on the steel beam's axial flexibility.
    rigid: true
    first_frequency_hz: 0.480
  damping:
    ratio: 0.05
    modes: [1, 2]
  rths:
    experimental_member: left_column
    interface_node: top_left     # the interface DOF: lateral displacement at the column's top
    test_bed:                    # the paper's test bed, Fig. 2, in place of the left column
      mass_kg: 580.0
      stiffness_n_per_m: 1403000.0
      damping_n_s_per_m: 0.0
