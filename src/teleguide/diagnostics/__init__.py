"""Measurements of the simulation that examples and benchmarks share (final-approach
geometry, outcome tables). Kept out of ``teleguide.sim`` so that editing one does not
change the simulation's code fingerprint, which would stop datasets from resuming."""
