"""A sweep killed midway (SIGKILL / SIGINT) loses only the points in flight; a rerun finishes the rest."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests._cli import default_sigint

pytestmark = pytest.mark.slow  # long SPICE or subprocess runs (CI runs them: `make test`)

REPO = Path(__file__).resolve().parents[1]
N_POINTS = 12
# v_step = 0.2 mV: about 0.3 s per point on one worker, so the sweep can be caught midway
ARGS = ["sweep", "--block", "diffpair_neuron", "--vary", f"r_load=lin:40k:60k:{N_POINTS}",
        "--set", "v_step=0.2m", "--workers", "1", "--engine", "batch", "--quiet", "--no-plots"]


def _entries(cache: Path) -> dict[Path, int]:
    return {p: p.stat().st_mtime_ns for p in (cache / "objects").glob("*/*.json")}


def _start(out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *ARGS, "--out", str(out)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=default_sigint)


def _wait_for_entries(proc, cache: Path, at_least: int, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(_entries(cache)) < at_least:
        assert proc.poll() is None, f"sweep ended early: {proc.communicate()}"
        assert time.monotonic() < deadline, "the sweep made no progress"
        time.sleep(0.01)


def _descendants(pid: int) -> list[int]:
    import psutil

    try:
        return [c.pid for c in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _alive(pids) -> list[int]:
    import psutil

    return [p for p in pids if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]


def _check_finished(out: Path, before: dict[Path, int]) -> None:
    from cosim.cli import main

    assert main([*ARGS, "--out", str(out), "--json"]) == 0
    after = _entries(out / "cache")
    # nothing that was cached before was recomputed (entries untouched), every point exactly once
    for path, mtime in before.items():
        assert after[path] == mtime, f"{path.name} was rewritten"
    doc = json.loads((out / "results.json").read_text())
    s = doc["summary"]
    assert s["points"] == N_POINTS and s["ok"] == N_POINTS and s["complete"]
    assert s["cached"] == len(before) and s["computed"] == N_POINTS - len(before)
    keys = (out / "cache" / "computed.log").read_text().split()[::2]
    assert len(keys) == len(set(keys)) == N_POINTS
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == N_POINTS and all(r["status"] == "ok" for r in rows)
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_sigkill_midway_then_rerun_finishes(tmp_path):
    from conftest import require

    try:
        import psutil  # noqa: F401  (comes with dask.distributed, in the test extra)
    except ImportError:
        require(False, "psutil is not installed (pip install '.[test]')")
    out = tmp_path / "out"
    proc = _start(out)
    try:
        _wait_for_entries(proc, out / "cache", 3)
        children = _descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the client only: its workers must notice and exit
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = _entries(out / "cache")
    assert 3 <= len(before) < N_POINTS
    deadline = time.monotonic() + 10
    while _alive(children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(children), "worker processes outlived the killed sweep"
    _check_finished(out, before)


def test_sigint_midway_writes_partial_results_then_rerun_finishes(tmp_path):
    out = tmp_path / "out"
    proc = _start(out)
    try:
        _wait_for_entries(proc, out / "cache", 2)
        os.killpg(proc.pid, signal.SIGINT)  # like Ctrl-C in a terminal: the whole process group
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err.decode()
    assert b"rerun the same command" in err
    partial = json.loads((out / "results.json").read_text())
    assert partial["summary"]["complete"] is False
    assert 2 <= partial["summary"]["ok"] < N_POINTS
    _check_finished(out, _entries(out / "cache"))
