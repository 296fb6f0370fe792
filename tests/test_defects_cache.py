"""Issue 11, item 2: a malformed sweep-cache entry is reported once, moved aside and recomputed."""

import json

import pytest

from cosim.cli import main
from cosim.sweep.cache import ResultCache

KEY = "ab" + "0" * 62
GOOD = {"status": "ok", "error": None, "metrics": {"gain": 2.0, "offset_V": float("nan")},
        "units": {"gain": "1"}, "checks": {}, "checks_ok": True}


def _corrupt(path, kind: str, key: str) -> None:
    """Replace the entry at ``path`` by one of the malformed forms the issue lists."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.is_file():
        path.unlink()
    if kind == "directory":
        path.mkdir()
        (path / "stray").write_text("x")
        return
    forms = {"null": None, "list": [], "string": "x", "no_status": {"key": key},
             "no_metrics": {"key": key, "status": "ok"},
             "string_metric": {**GOOD, "key": key, "metrics": {"gain": "2.0"}},
             "bool_metric": {**GOOD, "key": key, "metrics": {"gain": True}},
             "unknown_status": {**GOOD, "key": key, "status": "done"},
             "error_not_text": {**GOOD, "key": key, "status": "error", "error": 3},
             "units_not_table": {**GOOD, "key": key, "units": "V"}}
    if kind == "truncated":
        path.write_text(json.dumps({**GOOD, "key": key})[:25])
    else:
        path.write_text(json.dumps(forms[kind]))


KINDS = ["null", "list", "string", "no_status", "no_metrics", "string_metric", "bool_metric",
         "unknown_status", "error_not_text", "units_not_table", "truncated", "directory"]


@pytest.mark.parametrize("kind", KINDS)
def test_invalid_entry_is_reported_once_moved_aside_and_replaceable(tmp_path, capsys, kind):
    from cosim.output.messages import configure_cli

    configure_cli()  # the command line's stderr handler: this test passed alone only after a test that ran the CLI
    cache = ResultCache(tmp_path)
    _corrupt(cache.path(KEY), kind, KEY)
    assert cache.get(KEY) is None
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is invalid" in err and KEY in err
    assert not cache.path(KEY).exists()
    assert len(list((tmp_path / "invalid").iterdir())) == 1
    assert cache.get(KEY) is None and capsys.readouterr().err == ""  # reported once
    assert cache.put(KEY, dict(GOOD))
    assert cache.get(KEY)["metrics"]["gain"] == 2.0


def test_valid_entries_are_read_as_stored(tmp_path, capsys):
    cache = ResultCache(tmp_path)
    failed = {"status": "convergence", "error": "timestep too small", "metrics": {}}
    for key, record in ((KEY, GOOD), ("cd" + "1" * 62, failed)):
        assert cache.put(key, dict(record))
        assert {k: v for k, v in cache.get(key).items() if k != "key"}.keys() == record.keys()
    assert cache.invalid == 0 and capsys.readouterr().err == ""


def test_a_sweep_resumes_over_malformed_entries(tmp_path, capsys, ngspice_available):
    widths = ["60n", "80n", "100n", "120n", "140n", "160n", "180n", "200n", "220n", "240n",
              "260n", "280n"]
    argv = ["sweep", "--block", "diffpair_neuron", "--set", "v_step=20m", "--vary",
            "w_in=" + ",".join(widths[:len(KINDS)]), "--workers", "1", "--no-plots", "--quiet",
            "--json", "--out", str(tmp_path)]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)["summary"]
    assert first["computed"] == len(KINDS)
    doc = json.loads((tmp_path / "results.json").read_text())
    cache = ResultCache(tmp_path / "cache")
    for point, kind in zip(doc["points"], KINDS):
        _corrupt(cache.path(point["key"]), kind, point["key"])

    assert main(argv) == 0
    captured = capsys.readouterr()
    again = json.loads(captured.out)["summary"]
    assert (again["ok"], again["computed"], again["cached"]) == (len(KINDS), len(KINDS), 0)
    assert captured.err.count("is invalid") == len(KINDS) and "Traceback" not in captured.err
    assert len(list((tmp_path / "cache" / "invalid").iterdir())) == len(KINDS)

    assert main(argv) == 0  # everything valid again: nothing reported, nothing computed
    captured = capsys.readouterr()
    assert json.loads(captured.out)["summary"]["computed"] == 0
    assert "invalid" not in captured.err
