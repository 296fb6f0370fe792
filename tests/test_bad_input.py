"""Bad input is exit 2 with one clear line and nothing written (issue 11, items 4 and 6).

Output directories that cannot be used, cache variables pointing at files, corrupt data files
and explicit MNIST locations that cannot be read: each is refused before anything is simulated
or written, with a message naming the option (or variable) and what is wrong.
"""

import json
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from circuits.errors import InputError
from cosim.cli import main
from cosim.output.files import check_output_dir
from cosim.training import mnist, streams

REPO = Path(__file__).resolve().parents[1]

#: One cheap invocation of every command that writes under --out.
WRITERS = {
    "netlist": ["netlist", "diffpair_neuron"],
    "characterize": ["characterize", "diffpair_neuron"],
    "sweep": ["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n,120n", "--no-plots"],
    "cosim": ["cosim", "--neuron", "current", "--iterations", "0:3"],
    "closed-loop": ["closed-loop", "--samples", "1", "--builtin"],
    "train": ["train", "--epochs", "1"],
    "streams": ["streams", "--iterations", "0:3"],
    "demo": ["demo"],
}


def _one_line_error(capsys, starts: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith(starts), err
    return err


@pytest.mark.parametrize("command", sorted(WRITERS))
@pytest.mark.parametrize("where", ["a file", "under a file", "under /proc"])
def test_unusable_out_is_exit_2_before_any_work(command, where, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocker = tmp_path / "blocker"
    blocker.write_text("not a directory")
    out = {"a file": blocker, "under a file": blocker / "sub", "under /proc": Path("/proc/dwcosim-out")}[where]
    before = sorted(p.name for p in tmp_path.iterdir())
    t0 = time.perf_counter()
    assert main([*WRITERS[command], "--out", str(out)]) == 2
    assert time.perf_counter() - t0 < 2.0  # refused up front: nothing simulated or trained
    _one_line_error(capsys, f"dwcosim {command}: error: --out: {out}")
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no .sweep.lock, no partial files
    assert blocker.read_text() == "not a directory"


def test_check_output_dir_accepts_new_and_existing_directories(tmp_path):
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    assert check_output_dir(tmp_path) == tmp_path
    assert list(tmp_path.iterdir()) == []  # the probe leaves nothing behind
    link = tmp_path / "dangling"
    link.symlink_to(tmp_path / "nowhere" / "x")
    with pytest.raises(InputError, match="broken symbolic link"):
        check_output_dir(link / "out")


def test_cache_options_pointing_at_a_file_are_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n", "--cache", str(blocker),
                 "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, f"dwcosim sweep: error: --cache: {blocker} is a file")
    monkeypatch.setenv("DWCOSIM_CACHE", str(blocker))
    assert main(["characterize", "diffpair_neuron", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, f"dwcosim characterize: error: DWCOSIM_CACHE: {blocker} is a file")
    assert main(["params", "diffpair_neuron"]) == 0  # a command that never uses the cache still runs
    assert not (tmp_path / "o").exists()


def test_idx_header_whose_shape_product_overflows_is_an_input_error():
    """65536^4 = 2^64 wrapped to 0 in int64: the header-only file passed the size check and
    numpy's reshape raised a ValueError traceback."""
    payload = b"\x00\x00\x08\x04" + struct.pack(">IIII", 65536, 65536, 65536, 65536)
    with pytest.raises(mnist.MnistError, match="truncated IDX file"):
        mnist.parse_idx(payload)


@pytest.mark.parametrize("content", ["", "{", '{"w_max": 21.5}', '{"w_max": "x", "iteration": [0]}', "[1, 2]",
                                     None])
def test_corrupt_truncated_or_missing_golden_stream_is_an_input_error(content, tmp_path):
    path = tmp_path / "golden.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(InputError, match="make golden") as exc:
        streams.load_golden(path)
    assert exc.value.field == "golden stream"


def test_truncated_copy_of_the_real_golden_stream_is_refused(tmp_path):
    text = streams.golden_path().read_text()
    path = tmp_path / "golden.json"
    path.write_text(text[: len(text) // 2])
    with pytest.raises(InputError, match="is not readable JSON"):
        streams.load_golden(path)
    data = json.loads(text)
    data["y"] = data["y"][:-1]  # one array one sample short
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match="y must hold 50 finite numbers"):
        streams.load_golden(path)


def test_no_command_reads_the_golden_stream_at_import(tmp_path):
    """Block defaults use literals: even with the golden stream unreadable, `dwcosim params` and
    `dwcosim netlist` work (they used to fail at import)."""
    code = ("import builtins, io, pathlib\n"
            "real = io.open\n"
            "def guarded(file, *a, **k):\n"
            "    if 'golden' in str(file): raise OSError('golden stream read at import')\n"
            "    return real(file, *a, **k)\n"
            "builtins.open = io.open = guarded\n"
            "from cosim.cli import main\n"
            f"assert main(['params', 'gain_chain']) == 0\n"
            f"assert main(['netlist', '--all', '--out', {str(tmp_path / 'n')!r}]) == 0\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_cosim_with_a_corrupt_golden_stream_is_exit_2(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "golden.json"
    bad.write_text("{")
    monkeypatch.setattr(streams, "golden_path", lambda: bad)
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "empty-cache"))
    assert main(["cosim", "--neuron", "current", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, f"dwcosim cosim: error: golden stream: {bad} is not readable JSON")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("how", ["--mnist", "MNIST_DIR", "--mnist (no files)"])
@pytest.mark.parametrize("command", ["cosim", "streams", "closed-loop"])
def test_an_explicit_mnist_location_that_cannot_be_read_is_exit_2(how, command, tmp_path, capsys, monkeypatch):
    """It used to fall back to the golden stream (or built-in images) and exit 0."""
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "empty-cache"))
    location = tmp_path / "nonexistent"
    if how == "--mnist (no files)":
        location.mkdir()
    argv = [command, "--out", str(tmp_path / "o")] + (["--samples", "1"] if command == "closed-loop" else
                                                        ["--iterations", "0:3"])
    if how == "MNIST_DIR":
        monkeypatch.setenv("MNIST_DIR", str(location))
    else:
        argv += ["--mnist", str(location)]
    assert main(argv) == 2
    err = _one_line_error(capsys, f"dwcosim {command}: error: ")
    assert str(location) in err and ("no such directory" in err or "MNIST not found" in err)
    assert not (tmp_path / "o").exists()


def test_without_any_location_cosim_and_streams_fall_back_to_the_golden_stream(tmp_path, capsys, monkeypatch,
                                                                               ngspice_available):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "empty-cache"))
    assert main(["streams", "--iterations", "2:7", "--out", str(tmp_path / "s"), "--json"]) == 0
    out = capsys.readouterr()
    data = json.loads(out.out)
    golden = streams.load_golden()
    assert data["iteration"] == golden["iteration"][2:7].tolist() and data["w_max"] == golden["w_max"]
    assert "committed golden stream" in out.err
    assert main(["streams", "--iterations", "0:60", "--out", str(tmp_path / "s2")]) == 2  # not covered
    assert "needs MNIST" in capsys.readouterr().err
    assert main(["streams", "--epochs", "3", "--out", str(tmp_path / "s3")]) == 2  # not the paper setup
    assert "fetch-mnist" in capsys.readouterr().err
    assert main(["cosim", "--neuron", "current", "--iterations", "0:3", "--out", str(tmp_path / "c"), "--json"]) == 0
    assert "committed golden stream" in json.loads(capsys.readouterr().out)["stream_source"]


@pytest.mark.parametrize("spec, shown", [
    ('block = "diffpair_neuron"\nparams = 5\n', "params must be a table, got int 5"),
    ('block = "diffpair_neuron"\nfixed = [1]\n', "fixed must be a table, got list [1]"),
    ('target = ".."\n', "target: '..' is not a target kind; known target kinds: block, cosim"),
    ('target = "cosim"\nname = "current"\ntarget_options = { sample_fraction = "abc" }\n', "sample_fraction"),
    ('target = "cosim"\nname = "current"\ntarget_options = { mnist = [1] }\n', "mnist"),
])
def test_malformed_sweep_specs_are_exit_2(spec, shown, tmp_path, capsys):
    path = tmp_path / "spec.toml"
    path.write_text(spec)
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = _one_line_error(capsys, "dwcosim sweep: error: ")
    assert shown in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-5"])
def test_closed_loop_timeout_must_be_finite_and_positive(value, tmp_path, capsys):
    assert main(["closed-loop", "--timeout", value, "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "dwcosim closed-loop: error: --timeout: must be a finite number in (0, 604800] s")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("which", ["shared", "batch"])
@pytest.mark.parametrize("timeout", [float("inf"), float("nan"), 0.0])
def test_engines_refuse_a_timeout_that_never_ends(which, timeout, shared_engine, batch_engine):
    engine = shared_engine if which == "shared" else batch_engine
    from circuits.netlist import Op

    with pytest.raises(InputError, match="^timeout_s: must be a finite number"):
        engine.run("* t\nr1 a 0 1k\nv1 a 0 dc 1\n", [Op()], timeout_s=timeout)
    assert float(engine.run("* t\nr1 a 0 1k\nv1 a 0 dc 1\n", [Op()])["i(v1)"][0]) == pytest.approx(-1e-3)


@pytest.mark.parametrize("address", ["garbage", "inproc://x", "tcp://host", "tcp://host:99999", "http://h:1"])
def test_bad_dask_addresses_are_refused_at_once(address, tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n", "--dask", address,
                 "--out", str(tmp_path / "o")]) == 2
    assert time.perf_counter() - t0 < 2.0  # not a 60 s connection attempt
    _one_line_error(capsys, f"dwcosim sweep: error: --dask: {address!r}: expected SCHEME://HOST:PORT")
    assert not (tmp_path / "o").exists()


def test_an_unreachable_dask_scheduler_is_a_setup_error(tmp_path, capsys, monkeypatch):
    import socket

    from cosim.engines import remote

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(remote, "CONNECT_TIMEOUT_S", 2)
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n", "--dask", f"tcp://127.0.0.1:{port}",
                 "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port} within 2 s" in err and "Traceback" not in err


def test_sweep_cache_variable_pointing_at_a_file_is_exit_2(tmp_path, capsys, monkeypatch):
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    monkeypatch.setenv("DWCOSIM_SWEEP_CACHE", str(blocker))
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, f"dwcosim sweep: error: DWCOSIM_SWEEP_CACHE: {blocker} is a file, not a directory")
    assert not (tmp_path / "o").exists()


def test_mega_written_as_M_gets_a_hint(tmp_path, capsys):
    assert main(["netlist", "diffpair_neuron", "--set", "r_load=1M", "--out", str(tmp_path)]) == 2
    _one_line_error(capsys, "dwcosim netlist: error: r_load = 1M: outside the allowed range [100, 10meg] ohm "
                            "(1M is milli in SPICE; for mega write 1meg)")


def test_a_bad_yield_bound_is_reported_as_yield(tmp_path, capsys):
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n", "--yield", "x<=nan",
                 "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "dwcosim sweep: error: --yield: x: 'nan' is not a number")


def test_an_output_file_whose_place_is_a_directory_is_exit_2(tmp_path, capsys):
    """A directory named like a result file: refused in one line (it was an IsADirectoryError traceback)."""
    (tmp_path / "diffpair_neuron.cir").mkdir()
    assert main(["netlist", "diffpair_neuron", "--out", str(tmp_path)]) == 2
    _one_line_error(capsys, f"dwcosim netlist: error: --out: cannot write {tmp_path / 'diffpair_neuron.cir'}")


def test_ctrl_c_is_exit_130_with_one_line(monkeypatch, capsys, tmp_path):
    import cosim.commands.blocks as blocks

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(blocks, "_cmd_characterize", interrupted)
    from cosim import cli

    parser = cli.build_parser()
    args = parser.parse_args(["characterize", "diffpair_neuron", "--out", str(tmp_path / "o")])
    args.func = interrupted
    monkeypatch.setattr(cli, "build_parser", lambda: _Fixed(parser, args))
    assert cli.main(["characterize", "diffpair_neuron", "--out", str(tmp_path / "o")]) == 130
    assert capsys.readouterr().err == "dwcosim characterize: interrupted\n"


class _Fixed:
    """A parser that returns prepared arguments (so a command can be made to raise)."""

    def __init__(self, parser, args):
        self._parser, self._args = parser, args

    def parse_args(self, argv):
        return self._args

    def __getattr__(self, name):
        return getattr(self._parser, name)


def test_text_after_a_users_end_card_is_refused_for_both_engines():
    """ngspice -b stops at .end, the shared library read on: the two saw different circuits."""
    from circuits.errors import ParameterError
    from circuits.netlist import Op, compose

    with pytest.raises(ParameterError, match=r"netlist line 4: \.end is added by dwcosim"):
        compose("* c\nr1 a 0 1k\nv1 a 0 dc 1\n.end\nr2 a 0 1", [Op()])


@pytest.mark.parametrize("option, value, shown", [
    ("noise_seeds", "0", "target_options.noise_seeds: must be an integer in 1..1000, got 0"),
    ("noise_seeds", "2.7", "target_options.noise_seeds: must be an integer in 1..1000, got 2.7"),
    ("noise_seed", "1.5", "target_options.noise_seed: must be an integer in 0..4294967295, got 1.5"),
])
def test_cosim_sweep_target_integers_are_checked_not_truncated(option, value, shown, tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(f'target = "cosim"\nname = "current"\n[target_options]\nread = "norton"\nnoise = true\n'
                    f'{option} = {value}\niterations = "0:3"\n[params]\nread__v_source = ["1m"]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--dry-run"]) == 2
    _one_line_error(capsys, f"dwcosim sweep: error: {shown}")


def test_cosim_sweep_metrics_are_checked_before_anything_runs(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('target = "cosim"\nname = "current"\n[target_options]\niterations = "0:3"\n'
                    '[params]\nneuron__i_bias = ["5u"]\n')
    for extra, shown in ((["--best", "nosuch<=1", "--minimize", "i_write_nrmse"], "--best: metric 'nosuch'"),
                         (["--minimize", "nosuch"], "--minimize: objective 'nosuch'"),
                         (["--metric", "nosuch"], "--metric: metric 'nosuch'")):
        assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), *extra]) == 2
        err = _one_line_error(capsys, f"dwcosim sweep: error: {shown} is not reported by cosim:current")
        assert "i_write_nrmse_rms" in err
        assert not (tmp_path / "o").exists()  # no lock, no cache: nothing ran
