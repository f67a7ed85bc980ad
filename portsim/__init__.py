"""portsim: dual small-AGV formations in automated container terminals, co-simulated with SUMO."""

__version__ = "0.1.0"
