"""flexswim's model: a self-propelled flexible swimmer in 2D potential flow (panel method)."""

__version__ = "0.1.1"
