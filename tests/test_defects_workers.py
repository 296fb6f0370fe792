"""Issue 11, item 9: no worker started that is not needed; a worker whose parent left exits quietly."""

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.sweep import runner
from tests._cli import default_sigint

REPO = Path(__file__).resolve().parents[1]
ARGS = ["sweep", "--block", "diffpair_neuron", "--set", "v_step=20m", "--vary", "w_in=60n,120n",
        "--workers", "2", "--quiet", "--no-plots"]


def _sweep(out: Path, *args: str, **kwargs) -> subprocess.CompletedProcess:
    """``dwcosim sweep`` in a process of its own; returns once every process it started has
    closed its stderr (so that a late worker's traceback is in ``stderr``)."""
    return subprocess.run([sys.executable, "-m", "cosim.cli", *(args or ARGS), "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=120, **kwargs)


@pytest.fixture
def no_worker_start(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a sweep started workers it does not need")

    monkeypatch.setattr(runner.LocalBackend, "start", refuse)


def test_fully_cached_rerun_starts_no_worker_and_prints_no_traceback(tmp_path, capsys,
                                                                     ngspice_available, monkeypatch):
    out = tmp_path / "out"
    first = _sweep(out)
    assert first.returncode == 0 and "Traceback" not in first.stderr, first.stderr
    for _ in range(2):  # the tracebacks came from workers still starting when the client left
        again = _sweep(out)
        assert again.returncode == 0 and again.stderr == "", again.stderr
        assert "0 computed, 2 from cache" in again.stdout
    monkeypatch.setattr(runner.LocalBackend, "start",
                        lambda *a, **k: pytest.fail("workers started for a sweep the cache has"))
    assert main([*ARGS, "--out", str(out)]) == 0
    assert "0 computed, 2 from cache" in capsys.readouterr().out


def test_sweep_refused_by_the_lock_starts_nothing(tmp_path, ngspice_available, no_worker_start):
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".sweep.lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        refused = _sweep(out)
        assert refused.returncode == 2
        assert refused.stderr == f"dwcosim sweep: error: --out: another sweep is writing to {out}; use another output directory\n"
        assert main([*ARGS, "--out", str(out)]) == 2  # in-process: LocalBackend.start not called
    assert sorted(p.name for p in out.iterdir()) == [".sweep.lock"]


def test_sweep_refused_while_its_keys_are_computed_leaves_nothing(tmp_path, ngspice_available):
    # r_y_in = 10meg passes sgd_feedback's own checks, but the subtractor it derives gets
    # r_fb > 10meg: refused when the second point's netlist is rendered for its cache key,
    # after the first point (not cached) has started the workers
    out = tmp_path / "new" / "out"
    refused = _sweep(out, "sweep", "--block", "sgd_feedback", "--vary", "r_y_in=1meg,10meg",
                     "--workers", "2", "--quiet")
    assert refused.returncode == 2
    assert refused.stderr.startswith("dwcosim sweep: error: r_fb = ") and refused.stderr.count("\n") == 1
    assert not (tmp_path / "new").exists()


def test_engine_worker_whose_parent_left_exits_quietly(tmp_path):
    """The parent exits before its engine worker has said "ready"."""
    script = ("import os\n"
              "from cosim.engines.shared import SharedEngine\n"
              "engine = SharedEngine(start_method='fork')\n"
              "engine.start()\n"
              "print(engine._worker.process.pid, flush=True)\n"
              "os._exit(0)\n")
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0
    worker = int(done.stdout.split()[0])
    deadline = time.monotonic() + 10
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker), "the engine worker outlived its parent"
    assert done.stderr == "", done.stderr


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().split(")")[-1].split()[0] != "Z"


def test_ctrl_c_midway_prints_no_worker_traceback(tmp_path, ngspice_available):
    out = tmp_path / "out"
    # v_step = 0.2 mV: about 0.3 s a point, so Ctrl-C comes while the engines are simulating
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "sweep", "--block", "diffpair_neuron",
                             "--vary", "r_load=lin:40k:60k:12", "--set", "v_step=0.2m",
                             "--workers", "2", "--quiet", "--no-plots", "--out", str(out)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=default_sigint)
    try:
        deadline = time.monotonic() + 90
        while len(list((out / "cache" / "objects").glob("*/*.json"))) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the sweep made no progress"
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1].startswith("dwcosim sweep: interrupted")
