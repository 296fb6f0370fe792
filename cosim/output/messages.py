"""Messages through :mod:`logging`: progress, notes and warnings of the library go to the
``dwcosim`` logger (``dwcosim.<part>``), results to files and stdout.

A program or notebook sees them as it configures logging (``logging.basicConfig(level=logging.INFO)``
shows the progress; by default only warnings reach stderr). The command line installs one handler
that prints the bare message on stderr, as dwcosim always has: INFO by default, DEBUG with
``--verbose`` (each ngspice run, each sweep point), WARNING with ``--quiet`` (no progress).
"""

from __future__ import annotations

import logging
import sys

ROOT = "dwcosim"


def get_logger(part: str) -> logging.Logger:
    """The logger of one part of dwcosim: ``dwcosim.<part>``."""
    return logging.getLogger(f"{ROOT}.{part}")


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a message is emitted (pytest's capture, a redirect)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ sets it; the property always reads sys.stderr
        pass


def configure_cli(verbose: bool = False, quiet: bool = False) -> None:
    """The command line's messages: bare lines on stderr at INFO (DEBUG with ``verbose``, WARNING
    with ``quiet``); replaces any handler an earlier call installed."""
    logger = logging.getLogger(ROOT)
    for handler in [h for h in logger.handlers if isinstance(h, _StderrHandler)]:
        logger.removeHandler(handler)
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO)
    logger.propagate = False
    for name, child in logging.Logger.manager.loggerDict.items():  # the flags decide, not an earlier setLevel
        if name.startswith(ROOT + ".") and isinstance(child, logging.Logger):
            child.setLevel(logging.NOTSET)


def progress_wanted() -> bool:
    """Whether progress (INFO) messages would be shown: progress bars follow the same rule."""
    return logging.getLogger(ROOT).isEnabledFor(logging.INFO)
