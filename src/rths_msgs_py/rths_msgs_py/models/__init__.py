"""Plant models both the compensator and the simulator use: Table 3 plants, discretisation, ARX."""
