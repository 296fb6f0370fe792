"""The code in docs/api.md and docs/testing.md runs (issue 16): api.md's blocks top to bottom in
one namespace, testing.md's test files as a user's own suite (with the plugin), and the failure
messages testing.md shows are the ones the plugin prints."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]
DOCS = Path(__file__).resolve().parents[1] / "docs"

# pytester's in-process runs drop the modules they imported; block modules register on import.
__import__("circuits.registry").registry.all_blocks()


def code_blocks(path: Path, language: str) -> list[str]:
    """The fenced blocks of ``path`` whose info string is ``language`` ("" for bare fences)."""
    blocks, current, info = [], None, None
    for line in path.read_text().splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, info = [], line[3:].strip()
            else:
                if info == language:
                    blocks.append("".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def test_api_examples_run(tmp_path, monkeypatch, ngspice_available, capsys):
    from conftest import require

    blocks = code_blocks(DOCS / "api.md", "python")
    assert len(blocks) >= 6
    monkeypatch.chdir(tmp_path)
    import logging

    root, engines = logging.getLogger(), logging.getLogger("dwcosim.engines")
    saved = (list(root.handlers), root.level, engines.level)
    namespace = {"__name__": "__main__"}
    try:
        for k, code in enumerate(blocks):
            exec(compile(code, f"docs/api.md block {k + 1}", "exec"), namespace)
    finally:  # the examples configure logging as a program would: undo it for the other tests
        root.handlers[:] = saved[0]
        root.setLevel(saved[1])
        engines.setLevel(saved[2])
    printed = capsys.readouterr().out
    assert "points, output swing" in printed and "lambda_circuit" in printed
    assert "i_write NRMSE" in printed and "lowest supply current within 3 % of eq. 9" in printed
    require("test accuracy after 3 epochs" in printed, "MNIST_DIR not set: the training example did not run")


def test_testing_examples_pass_as_a_users_suite(pytester, ngspice_available):
    files = {}
    for code in code_blocks(DOCS / "testing.md", "python"):
        name = re.match(r"# (test_\w+\.py)\n", code)
        assert name, f"each example starts with its file name: {code[:60]!r}"
        files[name.group(1)[:-3]] = code
    assert len(files) >= 3
    pytester.makepyfile(**files)
    (ini,) = code_blocks(DOCS / "testing.md", "ini")
    pytester.makeini(ini)
    result = pytester.runpytest_inprocess()
    result.assert_outcomes(passed=len(files))


def test_testing_md_shows_the_messages_the_plugin_prints(dwcosim_block):
    from cosim.characterize.fitting import tan_sigmoid
    from cosim.testing import VectorNotFound, assert_waveform_close

    shown = code_blocks(DOCS / "testing.md", "")
    run = dwcosim_block("diffpair_neuron", w_in="240n", v_step="10m")
    v_in, v_out = run.x, run["v(outp)"] - run["v(outn)"]
    a = run.characterize().metrics["A_V"]
    with pytest.raises(AssertionError) as failure:
        assert_waveform_close(v_out, tan_sigmoid(v_in, a, 6.0), atol=2e-3, rtol=0.05, x=v_in, x_label="V_in",
                              unit="V", label="diffpair vs eq. 9, lambda 6", n_worst=3)
    assert str(failure.value) + "\n" in shown
    with pytest.raises(VectorNotFound) as missing:
        run["v(outpp)"]
    assert str(missing.value) + "\n" in shown
