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
def _origin(module: str) -> Path | None:
    """The source file of a project module (a package's ``__init__.py``), or None if none."""
    if module.split(".")[0] not in PROJECT_PACKAGES:
        return None
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):  # a parent that is not a package, or a name that is not a module
        return None
    if spec is None or not spec.has_location or not spec.origin or not spec.origin.endswith(".py"):
        return None
    return Path(spec.origin)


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
    """SHA-256 over the names and sources of the import closure of ``modules`` (once per process:
    a sweep client keys every point with it)."""
    h = hashlib.sha256()
    for module in import_closure(*modules):
        h.update(module.encode())
        h.update(b"\0")
        h.update(_origin(module).read_bytes())
        h.update(b"\0")
    return h.hexdigest()
