"""Exception types of the core: one per area, each message naming the input."""

from __future__ import annotations


class TwinError(Exception):
    """Base class of every error this package raises on purpose."""


class ModelError(TwinError, ValueError):
    """A robot, tool, process or optimisation input is invalid or the model cannot answer.

    The message names the input and says what is wrong with it.
    """


class OutputError(TwinError):
    """A result (figure, report, file) could not be written where asked."""


class SingularConfigurationError(ModelError):
    """The robot is (numerically) at a singular configuration for the asked quantity."""
