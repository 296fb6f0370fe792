"""Test helper: the ``dwcosim characterize BLOCK --json`` check every block's tests share."""

from __future__ import annotations

import json
from pathlib import Path

from cosim.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def characterize_cli(capsys, out_dir: Path, block: str, *options: str, keys: tuple[str, ...]) -> dict:
    """Run ``dwcosim characterize BLOCK OPTIONS --json --out OUT_DIR``; assert it exits 0, that
    the JSON it prints has every one of ``keys`` and that it wrote ``BLOCK_transfer.png``.
    Returns the JSON."""
    rc = main(["characterize", block, *options, "--json", "--out", str(out_dir)])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    for key in keys:
        assert key in data, f"{key!r} missing from the characterization JSON"
    assert (Path(out_dir) / f"{block}_transfer.png").read_bytes()[:8] == PNG_MAGIC
    return data


def default_sigint() -> None:
    """``preexec_fn`` for a child the test interrupts with SIGINT: restore the default action. A
    shell that starts pytest in the background (``cmd &`` without job control) leaves SIGINT
    ignored, the child inherits that, and Python then installs no KeyboardInterrupt handler."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
