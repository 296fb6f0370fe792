"""Running sweeps: local workers, cache, failures, outputs, best point, Monte-Carlo, Dask."""

import csv
import json

import pytest

from cosim.cli import main
from cosim.sweep import run_sweep, spec_from_mapping

SMALL = {"block": "diffpair_neuron", "fixed": {"v_step": "20m"},
         "params": {"w_in": ["60n", "240n"], "i_bias": {"log": ["2u", "10u"], "num": 2}}}


@pytest.fixture(scope="module")
def local_run(tmp_path_factory, ngspice_available):
    out = tmp_path_factory.mktemp("sweep")
    run = run_sweep(spec_from_mapping(SMALL), out, workers=2, progress=False)
    return run, out


def test_local_sweep_writes_csv_json_and_plots(local_run):
    run, out = local_run
    s = run.summary()
    assert (s["points"], s["ok"], s["failed"], s["computed"], s["cached"]) == (4, 4, 0, 4, 0)
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 4
    # headers carry the units: the parameters' from the block, the metrics' as reported
    assert {"point", "w_in [m]", "i_bias [A]", "lambda_circuit [1/V]", "status", "wall_s [s]"} <= set(rows[0])
    assert all(r["status"] == "ok" and float(r["wall_s [s]"]) > 0 for r in rows)
    doc = json.loads((out / "results.json").read_text())
    assert doc["summary"]["ok"] == 4 and len(doc["points"]) == 4
    # larger tail current -> larger supply current, by about the ratio of i_bias
    by = {(round(p["swept"]["w_in"] * 1e9), round(p["swept"]["i_bias"] * 1e6)): p["metrics"] for p in doc["points"]}
    assert by[(60, 10)]["supply_current_A"] / by[(60, 2)]["supply_current_A"] == pytest.approx(5, rel=0.05)
    assert (out / "plots" / "lambda_circuit_heatmap.png").stat().st_size > 1000
    assert (out / "plots" / "lambda_circuit_vs_w_in.png").is_file()
    assert not list(out.rglob("*.tmp"))


def test_repeated_sweep_computes_nothing(local_run):
    run, out = local_run
    again = run_sweep(spec_from_mapping(SMALL), out, workers=2, progress=False, plots=False)
    assert again.summary()["computed"] == 0 and again.summary()["cached"] == 4
    assert [r["metrics"] for r in again.records] == [r["metrics"] for r in run.records]
    # a wider sweep reuses the four points it shares
    wider = dict(SMALL, params={**SMALL["params"], "w_in": ["60n", "240n", "480n"]})
    third = run_sweep(spec_from_mapping(wider), out, workers=2, progress=False, plots=False)
    assert (third.summary()["cached"], third.summary()["computed"]) == (4, 2)
    log = (out / "cache" / "computed.log").read_text().split("\n")
    keys = [line.split()[0] for line in log if line]
    assert len(keys) == len(set(keys)) == 6


@pytest.mark.slow
def test_failed_points_are_recorded_and_the_sweep_goes_on(tmp_path, ngspice_available):
    # v_step = 0.02 mV: 120,001 DC points; 20 mV: 121. Calibrate both run times, then give the
    # points a simulation budget between them (geometric mean: the same margin on each side;
    # the ratio is about 30 on a quiet machine, so a loaded one still leaves a margin).
    data = {"block": "diffpair_neuron", "metrics": ["lambda_circuit"], "params": {"v_step": ["20m", "0.02m"]}}
    calib = run_sweep(spec_from_mapping(data), tmp_path / "calib", workers=1, progress=False, plots=False)
    fast, slow = (r["sim_s"] for r in calib.records)
    assert slow > 8 * fast, (fast, slow)
    budget = (fast * slow) ** 0.5
    out = tmp_path / "out"
    run = run_sweep(spec_from_mapping({**data, "timeout_s": budget}), out, workers=1,
                    progress=False, plots=False)
    assert [r["status"] for r in run.records] == ["ok", "timeout"]
    assert run.summary()["failed"] == 1 and run.summary()["statuses"] == {"ok": 1, "timeout": 1}
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert rows[1]["status"] == "timeout" and "limit" in rows[1]["error"]
    assert rows[1]["lambda_circuit [1/V]"] == "nan" and float(rows[0]["lambda_circuit [1/V]"]) > 0

    def no_nan(constant):
        raise AssertionError(f"results.json is not strict JSON: {constant}")

    doc = json.loads((out / "results.json").read_text(), parse_constant=no_nan)
    assert doc["points"][1]["metrics"]["lambda_circuit"] is None
    assert doc["points"][1]["status"] == "timeout" and doc["summary"]["failed"] == 1
    # timeouts are not cached: a rerun with enough time computes only that point
    rerun = run_sweep(spec_from_mapping(data), out, workers=1, progress=False, plots=False)
    assert [r["status"] for r in rerun.records] == ["ok", "ok"]
    assert (rerun.summary()["computed"], rerun.summary()["cached"]) == (1, 1)


def test_cli_best_point_and_command(tmp_path, capsys, ngspice_available):
    out = tmp_path / "o"
    args = ["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n,240n", "--vary", "i_bias=log:2u:10u:2",
            "--set", "v_step=20m", "--out", str(out), "--quiet", "--no-plots", "--workers", "2"]
    assert main(args + ["--best", "lambda_circuit>=5", "--minimize", "supply_current_A"]) == 0
    text = capsys.readouterr().out
    best = json.loads((out / "best.json").read_text())
    doc = json.loads((out / "results.json").read_text())
    feasible = [p for p in doc["points"] if p["metrics"]["lambda_circuit"] >= 5]
    assert feasible
    expect = min(feasible, key=lambda p: p["metrics"]["supply_current_A"])
    assert best["point"] == expect["point"]
    assert "dwcosim netlist diffpair_neuron --testbench" in text and "--set v_step=20m" in text
    assert best["command"] in text
    assert main(args + ["--best", "lambda_circuit>=500", "--minimize", "supply_current_A"]) == 1
    assert main(args + ["--metric", "no_such_metric"]) == 2
    assert "available: A_V" in capsys.readouterr().err


def test_monte_carlo_distribution_and_yield(tmp_path, ngspice_available):
    data = {"block": "diffpair_neuron", "fixed": {"v_step": "20m", "w_in": "240n", "l_in": "160n"},
            "metrics": ["output_offset_V", "lambda_circuit"],
            "montecarlo": {"samples": 8, "seed": 3,
                           "yield": {"output_offset_V": {"min": "-20m", "max": "20m"}}}}
    run = run_sweep(spec_from_mapping(data), tmp_path / "a", workers=2, progress=False)
    doc = json.loads((tmp_path / "a" / "results.json").read_text())
    (stats,) = doc["montecarlo"]
    offsets = [p["metrics"]["output_offset_V"] for p in doc["points"]]
    assert stats["metrics"]["output_offset_V"]["n"] == 8
    assert stats["metrics"]["output_offset_V"]["mean"] == pytest.approx(sum(offsets) / 8)
    inside = sum(-0.02 <= o <= 0.02 for o in offsets) / 8
    assert stats["yield"]["overall"] == pytest.approx(inside)
    assert [p["seed"] for p in doc["points"]] == list(range(3, 11))
    assert all(len(p["mismatch"]) == 4 for p in doc["points"])
    assert (tmp_path / "a" / "plots" / "output_offset_V_hist.png").is_file()
    # reproducible: a separate cache and out dir give the same numbers
    again = run_sweep(spec_from_mapping(data), tmp_path / "b", workers=1, progress=False, plots=False)
    assert [r["metrics"] for r in again.records] == [r["metrics"] for r in run.records]


def test_dask_cluster_gives_the_local_results(tmp_path, ngspice_available):
    from conftest import require

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        require(False, "dask.distributed is not installed (pip install '.[dask]')")
    data = {"block": "diffpair_neuron", "fixed": {"v_step": "20m"},
            "params": {"w_in": ["60n", "120n", "240n"], "l_in": ["80n", "160n"]}}
    local = run_sweep(spec_from_mapping(data), tmp_path / "local", workers=2, progress=False,
                      plots=False, engine="batch")
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      processes=True) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        dist = run_sweep(spec_from_mapping(data), tmp_path / "dask", dask=address, progress=False,
                         plots=False)
        with Client(address) as client:
            hosts = {r["pid"] for r in dist.records}
            assert len(client.scheduler_info()["workers"]) == 2
    assert dist.summary()["backend"] == "dask" and dist.summary()["computed"] == 6
    assert dist.engine == "batch" and len(hosts) >= 1
    assert dist.keys == local.keys
    assert [r["metrics"] for r in dist.records] == [r["metrics"] for r in local.records]
    assert all(r["status"] == "ok" for r in dist.records)


def test_best_can_minimize_a_swept_parameter(tmp_path, capsys, ngspice_available):
    """The smallest input-pair width that keeps the tanh deviation under 3 %: the objective is an axis."""
    argv = ["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n,120n,240n", "--set", "v_step=20m",
            "--out", str(tmp_path), "--quiet", "--no-plots", "--best", "max_deviation_pct<=3", "--minimize", "w_in"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "best point (smallest w_in = 6e-08 subject to max_deviation_pct<=3)" in out
    assert json.loads((tmp_path / "best.json").read_text())["objective"] == {"metric": "w_in", "value": 6e-08,
                                                                           "sense": "min"}
