"""The project's ngspice start-up file: the system spinit plus ``set num_threads=1``.

ngspice defaults to two OpenMP threads; two simulations at once on two cores
then spin-wait and run 70-270x slower. ``OMP_NUM_THREADS`` does not help; a
spinit found through ``SPICE_SCRIPTS`` does (read by the binary and the library).
The system spinit is copied because it loads the XSPICE code models from an
architecture-specific path that only the installed ngspice knows.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from circuits.errors import SetupError
from cosim.paths import cache_dir

ONE_THREAD = "set num_threads=1"
_SYSTEM_SPINIT = (
    Path("/usr/share/ngspice/scripts/spinit"),
    Path("/usr/local/share/ngspice/scripts/spinit"),
)


class NgspiceNotFound(SetupError):
    """ngspice (binary or scripts) is not installed."""


INSTALL_HINT = "apt-get install -y --no-install-recommends ngspice libngspice0 libngspice0-dev"


def system_spinit() -> Path:
    candidates = list(_SYSTEM_SPINIT)
    binary = shutil.which("ngspice")
    if binary:
        candidates.insert(0, Path(binary).resolve().parent.parent / "share/ngspice/scripts/spinit")
    for path in candidates:
        if path.is_file():
            return path
    raise NgspiceNotFound(f"ngspice's spinit not found (is ngspice installed? {INSTALL_HINT})")


def spinit_dir() -> Path:
    """Directory with the project's spinit; (re)written when the system one changes."""
    source = system_spinit()
    text = source.read_text()
    wanted = f"* dwcosim: system spinit ({source}) plus one OpenMP thread\n{text.rstrip()}\n{ONE_THREAD}\n"
    target_dir = cache_dir() / "ngspice-scripts"
    target = target_dir / "spinit"
    if not target.is_file() or target.read_text() != wanted:
        target_dir.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(wanted)
        os.replace(tmp, target)
    return target_dir


def ngspice_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for an ngspice process or library: our spinit, C numeric locale."""
    env = dict(os.environ if base is None else base)
    env["SPICE_SCRIPTS"] = str(spinit_dir())
    env["OMP_NUM_THREADS"] = "1"
    env["LC_NUMERIC"] = "C"
    return env
