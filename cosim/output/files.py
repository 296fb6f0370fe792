"""Files a person can open: JSON (numpy-aware) and atomic writes (never half-written)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from circuits.errors import InputError


class OutputError(InputError, OSError):
    """An output file that cannot be written where it was asked for (a directory in its place,
    no permission): the request is at fault (exit 2); an OSError too, for callers that treat any
    file-system failure alike."""

    def __init__(self, message: str):
        InputError.__init__(self, message, "out")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def to_json(data: Any, indent: int | None = 2) -> str:
    """JSON text of ``data`` (numpy arrays and scalars allowed); ``indent=None``: one line,
    written by the json module's C encoder (about 10x faster than indented)."""
    return json.dumps(data, indent=indent, default=_json_default)


_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write_bytes(path: Path, payload: bytes) -> None:
    """Write ``payload`` to ``path`` via a temporary file and rename: never half-written."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except (NotADirectoryError, FileExistsError, PermissionError) as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except (IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        Path(tmp).unlink(missing_ok=True)  # e.g. a directory where the file should go
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, data: Any) -> None:
    atomic_write_text(path, to_json(data) + "\n")


def check_output_dir(path, field: str = "out") -> Path:
    """Refuse, before anything is computed or written, a directory that cannot receive files.

    ``path`` may not exist yet (it is created when the first file is written); then its nearest
    existing ancestor must be a directory in which a directory can be made. Checked by making and
    removing an empty temporary directory there (so read-only mounts, ``/proc`` and missing
    permissions are found too); nothing is left behind. Raises InputError naming ``field``.
    """
    from circuits.errors import InputError

    target = Path(path).expanduser()
    probe_in = target
    while not probe_in.exists():
        if probe_in.is_symlink():  # a dangling link: nothing can be made through it
            raise InputError(f"{path}: {probe_in} is a broken symbolic link", field)
        parent = probe_in.parent
        if parent == probe_in:
            break
        probe_in = parent
    if not probe_in.is_dir():
        where = "is a file" if probe_in == target else f"is under {probe_in}, which is a file"
        raise InputError(f"{path} {where}, not a directory", field)
    try:
        os.rmdir(tempfile.mkdtemp(dir=probe_in, prefix=".dwcosim-probe-"))
    except OSError as exc:
        raise InputError(f"{path}: cannot write in {probe_in} ({exc.strerror or exc})", field) from None
    return target


def write_deck(out_dir: Path, files: dict[str, str], inline_models: bool = False) -> list[Path]:
    """Netlist files under ``out_dir`` that run anywhere with plain ``ngspice -b``: with the model
    card copied to ``out_dir/models/`` (where the decks include it from) unless it is inlined."""
    from circuits.model_cards import model_card_path
    from circuits.render import DECK_MODEL_PATH

    out_dir = Path(out_dir)
    written = []
    if not inline_models:
        target = out_dir / DECK_MODEL_PATH
        atomic_write_bytes(target, model_card_path().read_bytes())
        written.append(target)
    for name, text in files.items():
        atomic_write_text(out_dir / name, text)
        written.append(out_dir / name)
    return written


def write_result_files(out, files: dict) -> list[Path]:
    """A study's result files: ``{name: text}`` under ``out``, each written atomically; their paths in order."""
    paths = []
    for name, text in files.items():
        paths.append(Path(out) / name)
        atomic_write_text(paths[-1], text)
    return paths


def study_main(argv, prog: str, description: str, outputs: str, mnist_help: str | None, compute, files,
               arguments=None) -> int:
    """The command line of a ``python -m`` study that writes committed results: ``--out`` (checked before any
    work) and ``--mnist`` (none when ``mnist_help`` is None: the study reads no MNIST, and compute gets None);
    ``compute(mnist, log)`` makes the table, ``files(table)`` its ``{name: text}``. ``arguments(parser)``: adds the
    study's own options; then ``compute(mnist, log, args)`` gets them parsed.
    Bad input: the error on stderr and exit 2, nothing written. Prints the paths written."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--out", required=True, help=f"directory for {outputs}")
    if mnist_help is not None:
        parser.add_argument("--mnist", help=mnist_help)
    if arguments is not None:
        arguments(parser)
    args = parser.parse_args(argv)
    try:
        out = check_output_dir(args.out, "out")
        given = (getattr(args, "mnist", None), lambda m: print(m, file=sys.stderr, flush=True))
        table = compute(*given) if arguments is None else compute(*given, args)
    except InputError as exc:
        print(f"{prog.rsplit('.', 1)[-1]}: error: {exc}", file=sys.stderr)
        return 2
    for path in write_result_files(out, files(table)):
        print(path)
    return 0
