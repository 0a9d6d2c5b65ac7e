"""The numerical substructure: frames, integrators, ground motions, desired-displacement signals."""
