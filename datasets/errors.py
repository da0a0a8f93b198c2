"""Typed errors of roverslam. Library code raises them; only the CLI maps them to exit codes."""

from __future__ import annotations


class RoverslamError(Exception):
    """Base of every error the CLI reports as a clean message with exit code 2."""


class ConfigError(RoverslamError):
    """A scenario or option failed validation; the message names the field and the reason."""


class DatasetError(RoverslamError):
    """A dataset file is missing, truncated, corrupt or cannot be written; names the file."""
