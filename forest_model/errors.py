# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The exception hierarchy of forest_model."""

__all__ = [
    'BagFormatError',
    'CheckpointError',
    'ConfigError',
    'ForestError',
    'InvalidInputError',
]


class ForestError(Exception):
    """Base class of every error raised by forest_model."""


class InvalidInputError(ForestError, ValueError):
    """An input (image, mask, intent, request) is malformed; the message names the field."""


class BagFormatError(ForestError):
    """A bag or an ARMBench-style directory does not follow the documented schema."""


class CheckpointError(ForestError):
    """A checkpoint is missing, truncated or of an incompatible version."""


class ConfigError(ForestError, ValueError):
    """A configuration value is out of range or inconsistent."""
