"""Content-addressed store of point results.

Key = sha256 of: the target's ``cache_material`` (for blocks: the rendered
testbench netlist with the point's mismatch applied, its analysis cards, the
characterizer's source and the model card's hash) + engine name + ngspice
version + the cache format version. Identical points share one entry, so a
repeated, resumed or overlapping sweep recomputes nothing it already has.

Entries are JSON files ``objects/<k[:2]>/<k>.json`` written atomically
(temporary file + rename): a killed sweep leaves either a complete entry or
none. Only the sweep's client process writes entries. Every computed (not
cached) entry is also appended to ``computed.log`` (one line: key, time), an
audit of what was simulated.

Cached: successful points and deterministic failures (non-convergence, netlist
errors, characterization errors). Not cached: timeouts and engine crashes,
which depend on load and luck; they are retried on the next run.

Entries are validated when read: one that is not a record this module wrote
(hand-edited, from another version, a directory in its place) is reported once
on stderr, moved to ``invalid/`` and its point recomputed, so it can never
block a resumed sweep.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

from circuits.errors import InputError
from cosim.output.files import atomic_write_text, to_json

FORMAT = "dwcosim-sweep-cache-1"
CACHEABLE_STATUS = {"ok", "convergence", "netlist", "error"}


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def record_problem(record: object, key: str) -> str | None:
    """Why a stored entry is not a usable record of ``key`` (None: it is). Checks what the
    sweep's results rely on: status, metrics (numbers; NaN allowed, a failed point may have
    none), and the types of units, checks and error."""
    if not isinstance(record, dict):
        return f"holds {type(record).__name__} {json.dumps(record)[:40]}, not a record"
    if record.get("key") != key:
        return f"its key {str(record.get('key'))[:16]!r} is not its file's"
    if record.get("status") not in CACHEABLE_STATUS:
        return (f"status {record.get('status')!r}; a stored record has one of "
                f"{', '.join(sorted(CACHEABLE_STATUS))}")
    metrics = record.get("metrics")
    if not isinstance(metrics, dict):
        return "no metrics table"
    if record["status"] == "ok" and not metrics:
        return "an ok record with an empty metrics table (a successful point always has metrics)"
    bad = [name for name, value in metrics.items() if not _is_number(value)]
    if bad:
        return f"metric(s) {', '.join(bad[:3])} not a number"
    for field, kinds in (("units", dict), ("checks", dict), ("error", (str, type(None)))):
        if field in record and not isinstance(record[field], kinds):
            return f"{field} is {type(record[field]).__name__}"
    return None


def cache_key(material: str, engine: str, version: str) -> str:
    h = hashlib.sha256()
    for part in (FORMAT, engine, version, material):
        h.update(part.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


class ResultCache:
    def __init__(self, root: Path):
        self.root = Path(root)  # created by the first put: a sweep refused early writes nothing
        self.hits = 0
        self.writes = 0
        self.invalid = 0

    def path(self, key: str) -> Path:
        return self.root / "objects" / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict | None:
        """The stored record of ``key``, or None: missing, or invalid (then moved aside)."""
        path = self.path(key)
        try:
            record = json.loads(path.read_bytes())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:  # a directory, unreadable, not JSON
            self._set_aside(path, f"unreadable: {type(exc).__name__}: {exc}")
            return None
        problem = record_problem(record, key)
        if problem:
            self._set_aside(path, problem)
            return None
        self.hits += 1
        return record

    def _set_aside(self, path: Path, problem: str) -> None:
        """Move an invalid entry to ``invalid/`` (where it can be inspected) and say so once."""
        aside = self.root / "invalid" / f"{path.stem}.{time.time_ns()}{path.suffix}"
        try:
            aside.parent.mkdir(parents=True, exist_ok=True)
            os.replace(path, aside)
        except FileNotFoundError:  # another sweep sharing this cache moved it first
            return
        except OSError as exc:
            raise InputError(f"cache entry {path} is invalid ({problem}) and cannot be moved "
                             f"aside ({exc}); remove it") from None
        self.invalid += 1
        from cosim.output.messages import get_logger

        get_logger("sweep").warning(f"dwcosim sweep: cache entry {path} is invalid ({problem}); moved it to "
                                    f"{aside}, its point is computed again")

    def put(self, key: str, record: dict) -> bool:
        """Store ``record`` if its status is cacheable; returns whether it was stored."""
        if record.get("status") not in CACHEABLE_STATUS:
            return False
        # one line: the client writes one entry per point while the workers run, and
        # indented JSON (the pure-Python encoder) cost it 0.5 ms per point
        atomic_write_text(self.path(key), to_json({**record, "key": key}, indent=None) + "\n")
        with open(self.root / "computed.log", "a") as log:
            log.write(f"{key} {time.time():.3f}\n")
        self.writes += 1
        return True

    def clean_stale_temporaries(self, older_than_s: float = 60.0) -> int:
        """Remove temporary files a killed writer left behind (older than ``older_than_s``)."""
        removed, now = 0, time.time()
        for tmp in (self.root / "objects").glob("*/.*.tmp"):
            try:
                if now - tmp.stat().st_mtime > older_than_s:
                    tmp.unlink()
                    removed += 1
            except OSError:
                pass
        return removed

    def computed_keys(self) -> list[str]:
        log = self.root / "computed.log"
        if not log.is_file():
            return []
        return [line.split()[0] for line in log.read_text().splitlines() if line.strip()]


def default_cache_dir(out_dir: Path) -> Path:
    return Path(os.environ.get("DWCOSIM_SWEEP_CACHE", Path(out_dir) / "cache"))
