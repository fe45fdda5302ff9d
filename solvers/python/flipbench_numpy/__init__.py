"""The NumPy solver: the readable specification of the method (placeholder)."""
