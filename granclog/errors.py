"""Exception types shared by the library and the CLI error boundary."""


class GranclogError(Exception):
    """Base class of granclog's own errors."""


class ConfigError(GranclogError):
    """A bad configuration value. ``key`` names the offending key (dotted)."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")


class ParamError(GranclogError):
    """A bad engine parameter. ``param`` names it as the engine does (``"Ly"``,
    ``"delta"``); ``granclog.config`` maps it to the config key."""

    def __init__(self, param: str, message: str):
        self.param = param
        self.message = message
        super().__init__(f"{param}: {message}")


class EngineError(GranclogError):
    """The simulation cannot go on (pile past Ly, no foot to delete, ...)."""


class InvariantError(EngineError):
    """``dynamics.check`` found a broken invariant of the model: a defect of the engine."""


class DiskFullError(GranclogError):
    """Not enough free space (or quota) to write a file; the file already there is kept."""


class FileFormatError(GranclogError):
    """A file that is not a (complete) granclog run file."""


class ModelVersionError(FileFormatError):
    """A run file made by another version of the model than the installed engine."""
