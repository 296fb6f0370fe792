"""Batch engine: ``ngspice -b -r out.raw netlist.cir`` in a subprocess, raw file read into numpy."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Sequence

from circuits.validate import check_timeout
from circuits.netlist import Analysis, compose
from cosim.engines.errors import SimulationTimeout
from cosim.engines.log import classify_failure, log_run
from cosim.engines.rawfile import RawFileError, read_raw
from cosim.engines.result import SimulationResult
from cosim.engines.spinit import INSTALL_HINT, NgspiceNotFound, ngspice_environment


class BatchEngine:
    """Runs each simulation as its own ``ngspice -b`` process (robust, ~5 ms start-up)."""

    name = "batch"

    def __init__(self, executable: str = "ngspice"):
        path = shutil.which(executable)
        if path is None:
            raise NgspiceNotFound(f"{executable} not found on PATH; install it: {INSTALL_HINT}")
        self.executable = path
        self._env = ngspice_environment()

    def run(self, circuit: str, analyses: Sequence[Analysis], timeout_s: float = 120.0,
            workdir: Path | None = None, raw_path: Path | None = None) -> SimulationResult:
        """Simulate; with ``raw_path`` the raw file ngspice wrote is kept there."""
        timeout_s = check_timeout(timeout_s)
        netlist = compose(circuit, analyses)
        start = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="dwcosim-batch-") as tmp:
            tmp_path = Path(tmp)
            cir, raw = tmp_path / "circuit.cir", tmp_path / "out.raw"
            cir.write_text(netlist)
            try:
                proc = subprocess.run(
                    [self.executable, "-b", "-r", str(raw), str(cir)],
                    cwd=workdir or tmp_path, env=self._env, capture_output=True,
                    timeout=timeout_s, stdin=subprocess.DEVNULL,
                )
            except subprocess.TimeoutExpired as exc:
                log = (exc.stdout or b"").decode(errors="replace") + (exc.stderr or b"").decode(errors="replace")
                raise SimulationTimeout(f"ngspice ran past its {timeout_s:g} s limit and was killed", log)
            log = proc.stdout.decode(errors="replace") + proc.stderr.decode(errors="replace")
            plots = []
            if raw.is_file():
                try:
                    plots = read_raw(raw.read_bytes())
                except RawFileError as exc:
                    raise classify_failure(log + f"\n{exc}") from exc
                if raw_path is not None and proc.returncode == 0:
                    shutil.copyfile(raw, raw_path)
        expected = sum(1 for a in analyses)
        if proc.returncode != 0 or len(plots) < expected:
            raise classify_failure(log)
        elapsed = time.perf_counter() - start
        log_run(self.name, circuit, analyses, elapsed)
        return SimulationResult(plots=plots, log=log, engine=self.name, elapsed_s=elapsed)

    def close(self) -> None:
        """Nothing to release (one process per run)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
