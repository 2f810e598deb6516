"""erti.report."""
