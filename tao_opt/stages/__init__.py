"""Follow-up stages that carry out a recommendation (gradient ascent, multistart, ridgeline extrapolation)."""
