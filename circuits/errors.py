"""The one error tree of dwcosim.

Every error the tool raises on purpose derives from :class:`DwcosimError`, and the
command line catches that base once:

- :class:`InputError` (exit code 2): the user asked for something invalid. Its
  ``field`` names the offending setting in library terms (``t_sample``,
  ``mnist``, a block parameter); the CLI maps fields to its own flags.
  :class:`ParameterError` is the input error of a block parameter.
- :class:`RunError` (exit code 1): the request was valid but the run failed.
  :class:`SimulationError` means ngspice produced no usable result (its subclasses
  live in ``cosim.engines.errors``); :class:`SetupError` that something the run
  needs is missing or unreachable (ngspice not installed, a download refused).

This module sits at the bottom of the package layers (``circuits`` and ``cosim``
both import it) and imports nothing of the project.
"""

from __future__ import annotations


class DwcosimError(Exception):
    """Base of every error dwcosim raises on purpose."""

    #: Exit code the command line returns for this error.
    exit_code = 1


class InputError(DwcosimError, ValueError):
    """Invalid user input: the message says what is wrong and what is allowed.

    ``field`` (optional) is the library name of the setting, e.g. ``"t_sample"``;
    when given, ``str(error)`` reads ``"<field>: <detail>"`` and the CLI may
    replace the field by its flag (``--t-sample``).
    """

    exit_code = 2

    def __init__(self, message: str, field: str | None = None):
        self.field = field
        self.detail = message
        super().__init__(f"{field}: {message}" if field else message)

    def with_field_name(self, label: str) -> str:
        """The message with ``field`` shown as ``label`` (e.g. a command-line flag)."""
        return f"{label}: {self.detail}" if self.field else str(self)


class ParameterError(InputError):
    """A block parameter (or SPICE value) was refused; the message names it and the allowed range."""


class RunError(DwcosimError, RuntimeError):
    """A valid request that could not be carried out (exit code 1)."""

    exit_code = 1


class SimulationError(RunError):
    """ngspice did not produce results. ``log`` holds ngspice's output."""

    def __init__(self, message: str, log: str = ""):
        super().__init__(message)
        self.log = log


class SetupError(RunError):
    """Something the run needs is not installed or not reachable (ngspice, a download)."""
