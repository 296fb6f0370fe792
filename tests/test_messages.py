"""Messages through logging (issue 16): every command takes --quiet / --verbose, the CLI keeps its
look (bare lines on stderr), a program sees the messages only as it configures logging."""

from __future__ import annotations

import logging

import pytest

from cosim.cli import build_parser, main


def test_every_command_takes_quiet_and_verbose():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, command in sub.choices.items():
        flags = command._option_string_actions
        assert {"-q", "--quiet", "-v", "--verbose"} <= set(flags), name


def test_quiet_and_verbose_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as info:
        main(["params", "diffpair_neuron", "-q", "-v"])
    assert info.value.code == 2 and "--quiet and --verbose exclude each other" in capsys.readouterr().err


def test_cosim_progress_default_quiet_verbose(tmp_path, capsys, monkeypatch, ngspice_available):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    args = ["cosim", "--neuron", "current", "--iterations", "0:3"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    default = capsys.readouterr()
    assert default.err.startswith("stream: committed golden stream")  # today's look: the bare message
    assert "ngspice (shared)" not in default.err
    assert "PASS: i_write NRMSE" in default.out or "FAIL: i_write NRMSE" in default.out
    assert main([*args, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert main([*args, "--out", str(tmp_path / "c"), "--verbose"]) == 0
    verbose = capsys.readouterr().err
    assert "stream: committed golden stream" in verbose
    assert "ngspice (shared): co-simulation" in verbose or "ngspice (shared): " in verbose


def test_library_messages_reach_a_programs_logging():
    from cosim.cosimulation.harness import print_progress

    seen = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append((record.name, record.levelno, record.getMessage()))

    logger = logging.getLogger("dwcosim")
    handler, level = Keep(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)  # what the program asks for
    try:
        print_progress("window 1/3")
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert seen == [("dwcosim.cosim", logging.INFO, "window 1/3")]


def test_a_closed_stdout_ends_quietly():
    """`dwcosim params X | head -0`: the reader is gone; exit 141 (as a shell reports SIGPIPE), no traceback."""
    import subprocess
    import sys
    from pathlib import Path

    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "params", "gilbert_multiplier"],
                            cwd=Path(__file__).resolve().parents[1], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and "Traceback" not in err and "BrokenPipe" not in err, err
