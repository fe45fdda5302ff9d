"""The NumPy solver: the readable, float64 specification of the method (docs/method.md)."""

from .solver import NumpySolver
from .timestep import UnstableStepError

__all__ = ["NumpySolver", "UnstableStepError"]
