"""granclog: Manna-Herrmann pseudo-dynamics of granular outflow, clogging and internal avalanches."""

__version__ = "0.1.0"
