"""Exceptions raised by tether. Each names the problem so a user can fix it."""


class TetherError(Exception):
    """Base class for all tether errors."""


class ConfigError(TetherError):
    """A scene or task configuration is invalid; the message names the offending field."""


class CalibrationError(TetherError):
    """Camera calibration is missing or malformed."""


class DatasetError(TetherError):
    """A dataset on disk is missing, corrupt, or not a tether/LeRobot v3 dataset."""


class EpisodeError(TetherError):
    """An episode has inconsistent shapes, NaNs, or missing fields."""


class SimError(TetherError):
    """The simulator was asked for something it cannot do (unknown object, task, camera)."""
