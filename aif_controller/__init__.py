"""aif-sumo: an active inference model of a human driver, with emotion, co-simulated in SUMO."""

__version__ = "0.1.0"
