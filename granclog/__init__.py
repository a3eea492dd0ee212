"""granclog: Manna-Herrmann pseudo-dynamics of granular outflow, clogging and internal avalanches."""

__version__ = "0.1.0"

#: The version of the model's dynamics: which trajectories a run file's engine
#: makes. Bumped, in a commit of its own, by every change that alters a
#: trajectory; run files record it, and a file of another version is never
#: resumed, extended or pooled with this one (docs/model.md lists the versions).
MODEL_VERSION = 2
