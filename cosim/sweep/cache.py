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
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

from cosim.output.files import atomic_write_text, to_json

FORMAT = "dwcosim-sweep-cache-1"
CACHEABLE_STATUS = {"ok", "convergence", "netlist", "error"}


def cache_key(material: str, engine: str, version: str) -> str:
    h = hashlib.sha256()
    for part in (FORMAT, engine, version, material):
        h.update(part.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


class ResultCache:
    def __init__(self, root: Path):
        self.root = Path(root)
        (self.root / "objects").mkdir(parents=True, exist_ok=True)
        self.hits = 0
        self.writes = 0

    def path(self, key: str) -> Path:
        return self.root / "objects" / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict | None:
        path = self.path(key)
        try:
            record = json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):  # unreadable: treat as missing, it will be rewritten
            return None
        if record.get("key") != key:
            return None
        self.hits += 1
        return record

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
