"""The version of the installed ngspice, asked once per process (``ngspice -v``).

Results carry it (sweep cache keys, stored block references, netlist headers) so that
numbers from another ngspice are never taken for this one's.
"""

from __future__ import annotations

import subprocess
from functools import lru_cache

_VERSION_PROBE: subprocess.Popen | None = None


def _start_version_probe() -> subprocess.Popen:
    return subprocess.Popen(["ngspice", "-v"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            stdin=subprocess.DEVNULL, text=True)


def prefetch_ngspice_version() -> None:
    """Start ``ngspice -v`` in the background; :func:`ngspice_version` collects it (saves its
    15 ms when there is other work to do meanwhile)."""
    global _VERSION_PROBE
    if _VERSION_PROBE is None and ngspice_version.cache_info().currsize == 0:
        try:
            _VERSION_PROBE = _start_version_probe()
        except OSError:  # reported by ngspice_version
            _VERSION_PROBE = None


@lru_cache(maxsize=1)
def ngspice_version() -> str:
    """First line of ``ngspice -v`` naming the version (e.g. ``** ngspice-39 : ...``)."""
    global _VERSION_PROBE
    probe, _VERSION_PROBE = _VERSION_PROBE, None
    try:
        if probe is None:
            probe = _start_version_probe()
        stdout, _ = probe.communicate(timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        if probe is not None:
            probe.kill()
            probe.wait()
        return "ngspice-unavailable"
    for line in stdout.splitlines():
        if "ngspice-" in line.lower():
            return line.strip("* ").strip()
    return stdout.strip().splitlines()[0] if stdout.strip() else "ngspice-unknown"


def deck_provenance(command: str, inline_models: bool = False):
    """The provenance a netlist file written by ``command`` carries: the checkout's git commit
    (when run from one) and the installed ngspice's version."""
    from circuits.render import Provenance
    from cosim.paths import git_commit

    return Provenance(command=command, git_commit=git_commit(), ngspice=ngspice_version(),
                      inline_models=inline_models)
