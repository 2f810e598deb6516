"""erti.inference.moves."""
