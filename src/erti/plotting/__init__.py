"""erti.plotting."""
