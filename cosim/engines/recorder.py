"""The exact decks of a run, for a reviewer: every netlist an engine simulates, written so that
plain ``ngspice -b -r NAME.raw NAME.cir`` reruns it from any folder.

:class:`DeckRecorder` wraps an engine (the same ``run()``): before each simulation it writes the
netlist text the engine is given, with its provenance header, the model card included from the
folder's own copy (``models/``), and every file the netlist reads (filesource stimulus, included
tables) copied under ``data/<deck>/`` and referenced relatively (ngspice resolves both against
the deck's folder). With ``keep_raw`` ngspice's own binary raw file of the run is kept beside it
(``raw/<deck>.raw``). ``decks.json`` lists the decks in the order they ran.

Only comment lines and file paths differ from what the engine simulated; the decks are written
before the run, so a run that fails leaves the deck that failed.
"""

from __future__ import annotations

import os
import re
import shutil
import threading
from pathlib import Path
from typing import Sequence

from circuits.model_cards import model_card_path
from circuits.netlist import Analysis, circuit_title, compose
from circuits.params import spice_comment
from circuits.render import DECK_MODEL_PATH, model_card_sha256
from cosim.output.files import atomic_write_text, write_deck, write_json
from cosim.engines.wrapper import WrappedEngine

#: A quoted file path in a card (filesource's file="..."): rewritten to the deck's copy.
_QUOTED_FILE = re.compile(r'(\bfile\s*=\s*")([^"]+)(")', re.IGNORECASE)
#: An .include card (its path unquoted, as dwcosim writes them).
_INCLUDE = re.compile(r"^(\.include\s+)(\S+)\s*$", re.IGNORECASE)


def _slug(title: str) -> str:
    words = re.sub(r"[^a-z0-9]+", "_", title.lower()).strip("_").split("_")
    words = [w for w in words if w not in {"dwcosim"}]
    return "_".join(words[:6]) or "deck"


class DeckRecorder(WrappedEngine):
    """An engine that writes every netlist it simulates under ``deck_dir`` (see the module).

    ``command``: the command line the decks' headers name; ``keep_raw``: keep ngspice's binary
    raw file of every run (``deck_dir/raw/``)."""

    def __init__(self, inner, deck_dir: Path, command: str, keep_raw: bool = False):
        super().__init__(inner)
        self.deck_dir = Path(deck_dir)
        self.command = command
        self.keep_raw = keep_raw
        self.decks: list[dict] = []
        self._card_copied = False
        self._lock = threading.Lock()  # threads that simulate at once (closed-loop shards) number decks in turn

    def run(self, circuit: str, analyses: Sequence[Analysis], timeout_s: float = 120.0, **kwargs):
        with self._lock:
            stem = f"{len(self.decks) + 1:03d}_{_slug(circuit_title(circuit))}"
            entry = self._write(stem, circuit, analyses)
            if self.keep_raw:
                raw = self.deck_dir / "raw" / f"{stem}.raw"
                raw.parent.mkdir(parents=True, exist_ok=True)
                kwargs["raw_path"] = raw
                entry["raw"] = f"raw/{stem}.raw"
            self.decks.append(entry)
            write_json(self.deck_dir / "decks.json", {"command": self.command, "decks": self.decks})
        return self.inner.run(circuit, analyses, timeout_s=timeout_s, **kwargs)

    def _write(self, stem: str, circuit: str, analyses: Sequence[Analysis]) -> dict:
        from circuits import __version__
        from cosim.engines.version import ngspice_version
        from cosim.paths import git_commit

        card = model_card_path().resolve()
        data: list[str] = []

        def local(path_text: str) -> str:
            source = Path(path_text)
            if not source.is_absolute() or not source.is_file():
                return path_text  # not ours to move (ngspice reports a missing file itself)
            if source.resolve() == card:
                return DECK_MODEL_PATH
            relative = f"data/{stem}/{source.name}"
            target = self.deck_dir / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
            data.append(relative)
            return relative

        lines = []
        for line in compose(circuit, analyses).split("\n"):
            include = _INCLUDE.match(line)
            if include:
                line = include.group(1) + local(include.group(2))
            else:
                line = _QUOTED_FILE.sub(lambda m: m.group(1) + local(m.group(2)) + m.group(3), line)
            lines.append(line.replace(str(card), DECK_MODEL_PATH))  # comments that name the card too
        commit = git_commit()
        header = [
            f"* Simulated by dwcosim {__version__}{f' (git {commit})' if commit else ''} for "
            f"`{spice_comment(self.command)}`: deck {len(self.decks) + 1} of the run, as the engine ran it "
            "(comments and file paths aside).",
            f"* Run: ngspice -b -r {stem}.raw {stem}.cir (simulated with {spice_comment(ngspice_version())})",
            f"* Models: file {DECK_MODEL_PATH}, SHA-256 {model_card_sha256()}"
            + (f"; data: data/{stem}/ ({len(data)} files)" if data else ""),
        ]
        text = "\n".join(lines[:1] + header + lines[1:])
        if not self._card_copied:  # the model card beside the decks
            write_deck(self.deck_dir, {})
            self._card_copied = True
        atomic_write_text(self.deck_dir / f"{stem}.cir", text)
        return {"deck": f"{stem}.cir", "title": lines[0].lstrip("* "), "analyses": [a.card() for a in analyses],
                "data": data}

    def summary(self, base: Path | None = None) -> dict:
        """What a results file says about the decks: where they are, relative to ``base`` (the run's
        folder; default: the decks' folder's parent)."""
        where = Path(os.path.relpath(self.deck_dir, base)).as_posix() if base is not None else self.deck_dir.name
        return {"dir": where, "files": [d["deck"] for d in self.decks],
                "run": f"ngspice -b -r NAME.raw NAME.cir (in {where}/)",
                **({"raw": [d["raw"] for d in self.decks]} if self.keep_raw else {})}

