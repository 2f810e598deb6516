"""erti.inference."""
