"""Control layer: model-based controllers and their model sweeps."""
