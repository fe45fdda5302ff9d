"""flipbench: validation toolkit and benchmark harness for hybrid particle/grid liquid solvers."""

__version__ = "0.1.0"
