# The maRTHS benchmark's experimental setup (OpenFresco's term): two horizontal actuators on a
# rigid coupler at the controlled node, joint 7 (the facts sheet's 3.5). Each attachment is
# (xv, yv) from the node in m: actuator 1 0.127 m below it, actuator 2 0.127 m above, both
# 0.2667 m from it horizontally. A stroke is x + d (cos(theta + alpha) - cos(alpha)).
setup:
  type: rigid_coupler
  attachments_m:
    - [0.2667, -0.127]
    - [0.2667, 0.127]
