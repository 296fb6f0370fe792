"""Issue 11, item 3: one sweep per --out, locked until its last file is written."""

import json
import subprocess
import sys
import time

import pytest

from cosim.cli import main
from circuits.errors import InputError
from cosim.sweep import run_sweep, spec_from_mapping

ARGS = ["sweep", "--block", "diffpair_neuron", "--set", "v_step=20m", "--vary", "w_in=60n,120n",
        "--workers", "1", "--quiet"]

# The first sweep, slowed at its write: results.json's temporary file exists, the rename
# waits until the test says go (or 60 s pass).
SLOW_WRITER = r"""
import os, sys, time
from pathlib import Path
import cosim.output.files as common

writing, go = Path(sys.argv[1]), Path(sys.argv[2])

class _SlowRenameOs:
    def __getattr__(self, name):
        return getattr(os, name)

    @staticmethod
    def replace(src, dst):
        if Path(dst).name == "results.json":
            writing.touch()
            deadline = time.monotonic() + 60
            while not go.exists() and time.monotonic() < deadline:
                time.sleep(0.02)
        os.replace(src, dst)

common.os = _SlowRenameOs()
from cosim.cli import main
sys.exit(main(sys.argv[3:]))
"""


def test_second_sweep_is_refused_while_the_first_writes(tmp_path, capsys, ngspice_available):
    out, writing, go = tmp_path / "out", tmp_path / "writing", tmp_path / "go"
    first = subprocess.Popen([sys.executable, "-c", SLOW_WRITER, str(writing), str(go), *ARGS,
                              "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 120
        while not writing.exists():
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline, "the first sweep never reached its write"
            time.sleep(0.05)
        assert list(out.glob(".results.json.*.tmp"))  # mid-write
        rc = main([*ARGS, "--out", str(out)])
        err = capsys.readouterr().err
        assert rc == 2 and f"another sweep is writing to {out}" in err
        assert list(out.glob(".results.json.*.tmp")), "the refused sweep removed the first one's file"
    finally:
        go.touch()
        stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr
    assert "Traceback" not in stderr
    assert json.loads((out / "results.json").read_text())["summary"]["ok"] == 2
    assert not list(out.rglob("*.tmp"))


def test_unwritten_run_keeps_the_directory_until_closed(tmp_path, ngspice_available):
    spec = spec_from_mapping({"block": "diffpair_neuron", "fixed": {"v_step": "20m"},
                              "params": {"w_in": ["60n"]}})
    run = run_sweep(spec, tmp_path, workers=1, progress=False, write=False)
    with pytest.raises(InputError, match="another sweep is writing"):
        run_sweep(spec, tmp_path, workers=1, progress=False)
    run.close()
    with run_sweep(spec, tmp_path, workers=1, progress=False, write=False) as again:
        assert again.summary()["cached"] == 1
    del again  # closed already; the finalizer does nothing twice
    run_sweep(spec, tmp_path, workers=1, progress=False, plots=False)
    # a run that is dropped without close() releases the directory too
    run_sweep(spec, tmp_path, workers=1, progress=False, write=False)
    assert run_sweep(spec, tmp_path, workers=1, progress=False, plots=False).cached == 1
