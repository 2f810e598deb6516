"""erti.forward."""
