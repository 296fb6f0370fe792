"""What a cached result depends on in the project's own code: the import closure of its target.

A sweep point is cached under a key that covers the code that computed it. Hashing only the
characterizer's file missed edits of what it imports (the shared op-amp metrics, the tan-sigmoid
fit, the engines). :func:`import_closure` follows every ``import`` and ``from ... import`` of the
project's packages (``circuits``, ``cosim``), at module level and inside functions, statically
(the files are parsed, not imported: the sweep client needs none of a target's dependencies),
and :func:`code_fingerprint` hashes the sources of everything found.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
from functools import lru_cache
from pathlib import Path

PROJECT_PACKAGES = ("circuits", "cosim")


@lru_cache(maxsize=None)
def _package_dir(top: str) -> Path | None:
    spec = importlib.util.find_spec(top)  # a top-level package: locating it runs nothing else
    return Path(spec.origin).parent if spec is not None and spec.origin else None


@lru_cache(maxsize=None)
def _origin(module: str) -> Path | None:
    """The source file of a project module (a package's ``__init__.py``), or None if none; found on
    disk from the package's folder, never by importing (``find_spec`` of ``a.b.c`` would run ``a.b``:
    a name imported from a module, like ``cosim.output.plotting.new_figure``, would import matplotlib)."""
    top, *rest = module.split(".")
    if top not in PROJECT_PACKAGES:
        return None
    base = _package_dir(top)
    if base is None:
        return None
    path = base.joinpath(*rest)
    for candidate in (path / "__init__.py", path.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


@lru_cache(maxsize=None)
def _imports_of(module: str) -> tuple[str, ...]:
    """Project modules that ``module``'s source names in any import statement (and its parents)."""
    path = _origin(module)
    if path is None:
        return ()
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against this module's package
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)  # names that are submodules
    closure = set()
    for name in found:
        parts = name.split(".")
        for k in range(1, len(parts) + 1):  # a submodule import runs its parents' __init__
            closure.add(".".join(parts[:k]))
    return tuple(sorted(m for m in closure if _origin(m) is not None and m != module))


def import_closure(*modules: str) -> list[str]:
    """Every project module reachable from ``modules`` by imports (``modules`` included), sorted."""
    seen: set[str] = set()
    todo = [m for m in modules if _origin(m) is not None]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        todo.extend(_imports_of(module))
    return sorted(seen)


@lru_cache(maxsize=64)
def code_fingerprint(*modules: str) -> str:
    """SHA-256 over the names and sources of the import closure of ``modules``.

    Once per process (a sweep client keys every point with it), and across processes through a
    small file in the per-user cache: a fingerprint is reused while every file of its closure has
    the same size and modification time (parsing the ~30 files costs ~85 ms of a sweep's start)."""
    store_path = _store_path()
    store = _read_store(store_path)
    key = "|".join(modules)
    entry = store.get(key)
    if _still_valid(entry):
        return entry["sha256"]
    h = hashlib.sha256()
    files = {}
    for module in import_closure(*modules):
        path = _origin(module)
        h.update(module.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
        files[module] = [str(path), *_stat(str(path))]
    store[key] = {"sha256": h.hexdigest(), "files": files}
    _write_store(store_path, store)
    return store[key]["sha256"]


def _still_valid(entry) -> bool:
    """Every module of a stored closure is still found in the same file, of the same size and time
    (an edit that changed a module's imports changed its file, so the closure is re-derived)."""
    if not (isinstance(entry, dict) and isinstance(entry.get("sha256"), str) and isinstance(entry.get("files"), dict)):
        return False
    for module, where in entry["files"].items():
        path = _origin(module)
        if path is None or not isinstance(where, list) or where != [str(path), *_stat(str(path))]:
            return False
    return True


def _stat(path: str) -> list:
    try:
        s = Path(path).stat()
    except OSError:
        return [None, None]
    return [s.st_size, s.st_mtime_ns]


def _store_path() -> Path:
    from cosim.paths import cache_dir

    return cache_dir() / "code-fingerprints.json"


def _read_store(path: Path) -> dict:
    import json

    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_store(path: Path, store: dict) -> None:
    """Best effort: the store only saves time; an unwritable cache costs the parse, nothing else."""
    from cosim.output.files import write_json

    try:
        write_json(path, store)
    except OSError:
        pass
