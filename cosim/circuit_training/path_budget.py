"""Where along the path the steering writes' error is made: stage budgets of the input-NRMSE study's points.

The input-NRMSE study (docs/results/input_nrmse) brings both co-simulated inputs within NRMSE 0.10 at 1 ns on the
golden window, but not at 0.5 ns (0.20 / 0.24), and not at 1 ns on a later window (iterations 100-150: 1.01 / 0.54).
Which stage makes that error? Each case here is one of its co-simulations run twice with every stage recorded
(``CosimConfig.probe_stages``): at its sample time and at SETTLED_T_SAMPLE_S, where every stage settles; then
:func:`cosim.cosimulation.stage_budget.stage_budget` gives each stage's lateness (its value at the sample points
against its settled value, over its settled range), its own lateness (what it adds to what its inputs bring: its DC
transfer fitted on the settled run, applied to its inputs at the fast points), and each write's settling, own and
static parts. The cases: the complementary design point and the study's last step at 1 ns and 0.5 ns, the last step
at 0.5 ns without the neuron's parasitics, and the last step at 1 ns on iterations 100-150; beside them the paper's
path (current neuron, sgd_feedback's op-amp subtractors) at 1 ns on the ideal read.

    python -m cosim.circuit_training.path_budget --out docs/results/path_budget [--mnist DIR]

writes path_budget.json and path_budget.md (about 15 s here). It needs MNIST (the inputs' streams) and the committed
input-NRMSE study (its tuned feedback points).
"""

from __future__ import annotations

import dataclasses
import sys

#: The slower sample time every case is compared with: the input-NRMSE study's settled run.
SETTLED_T_SAMPLE_S = 5e-9
#: (label, which committed step: 0 the design point, -1 the last, sample time s, iterations, neuron parasitics).
CASES = (
    ("design point, 1 ns", 0, 1e-9, (0, 50), True),
    ("design point, 0.5 ns", 0, 0.5e-9, (0, 50), True),
    ("last step, 1 ns", -1, 1e-9, (0, 50), True),
    ("last step, 0.5 ns", -1, 0.5e-9, (0, 50), True),
    ("last step, 0.5 ns, no neuron parasitics", -1, 0.5e-9, (0, 50), False),
    ("last step, 1 ns, iterations 100-150", -1, 1e-9, (100, 150), True),
)
#: The paper's path beside them: the current neuron and sgd_feedback (op-amp subtractors) at 1 ns per sample on the
#: ideal read (as the report's two-paths table runs it), the same inputs and window.
PAPER_CASE = ("the paper's path (current neuron, sgd_feedback), 1 ns, ideal read", 1e-9, (0, 50))
LEAVES_OUT = (
    "each case is one noiseless co-simulation of the input-NRMSE study (its realistic read: norton column, row "
    "gating, the neuron's parasitics unless the case says otherwise, the ideal virtual ground; nominal devices, 27 C; "
    "the node's line lumped) and everything that study leaves out (docs/results/input_nrmse)",
    "a stage's lateness is against the same circuit at 5 ns per sample, not against its analytic function; its own "
    "figure rests on a fit of its DC transfer over the settled run's 50 samples (its residual is given)",
    "the steering cells are not probed inside: their own figure is their write's, from the line and x",
    "the paper's path runs on the ideal read (an ideal current source into the neuron: no column, parasitics or "
    "noise), as the report's two-paths table runs it",
)


def case_config(step: dict, t_sample_s: float, window: tuple[int, int], parasitics: bool):
    """The input-NRMSE study's co-simulation of a committed ``step`` at ``t_sample_s`` over ``window``, stages probed."""
    from cosim.circuit_training.energy_levers import cosim_config
    from cosim.circuit_training.front_end_floor import realistic_read
    from cosim.circuit_training.input_nrmse import feedback_values
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS

    values = feedback_values(step["feedback"], step["feedback_tuned"], step["c_line_per_cell_F"])
    read = dataclasses.replace(realistic_read(step["neuron_gain"]), parasitics=parasitics)
    return dataclasses.replace(cosim_config(values, COSIM_INPUTS, t_sample_s, read, step["neuron"]),
                               start=window[0], stop=window[1], probe_stages=True)


def budget_of(engine, config, mnist) -> dict:
    """The stage budget of a probed ``config``: it and the same at SETTLED_T_SAMPLE_S, on one stream."""
    from cosim.cosimulation import harness
    from cosim.cosimulation.stage_budget import stage_budget

    stream, _ = harness.load_stream(config, mnist)
    settled = dataclasses.replace(config, t_sample=SETTLED_T_SAMPLE_S)
    return stage_budget(harness.run(config, engine, stream=stream), harness.run(settled, engine, stream=stream))


def case_budget(engine, step: dict, t_sample_s: float, window: tuple[int, int], parasitics: bool, mnist) -> dict:
    """One case's stage budget: the co-simulation at ``t_sample_s`` and at SETTLED_T_SAMPLE_S on the same stream."""
    return budget_of(engine, case_config(step, t_sample_s, window, parasitics), mnist)


def paper_budget(engine, t_sample_s: float, window: tuple[int, int], mnist) -> dict:
    """The paper's path's stage budget (PAPER_CASE): current neuron, sgd_feedback, the ideal read, the same inputs."""
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    return budget_of(engine, harness.CosimConfig(neuron="current", pulse="0.5ns", t_sample=t_sample_s,
                                                 inputs=COSIM_INPUTS, start=window[0], stop=window[1],
                                                 probe_stages=True), mnist)


def path_budget(engine, mnist=None, log=None) -> dict:
    """Every case of CASES: a dict for path_budget.json."""
    from circuits.errors import InputError
    from cosim.circuit_training.node_budget import committed_study
    from cosim.paths import input_nrmse_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    if locate_if_any(mnist) is None:
        raise InputError("the study co-simulates the inputs' writes: give --mnist DIR (or set MNIST_DIR)", "mnist")
    steps = committed_study(input_nrmse_path, "input-NRMSE study")["steps"]
    cases = []
    for i, (label, which, t, window, parasitics) in enumerate(CASES, 1):
        log(f"[{i}/{len(CASES)}] {label} ...")
        step = steps[which]
        cases.append({"label": label, "step": step["name"], "t_sample_s": t, "iterations": list(window),
                      "neuron_parasitics": parasitics,
                      "budget": case_budget(engine, step, t, window, parasitics, mnist)})
    label, t, window = PAPER_CASE
    log(f"{label} ...")
    paper = {"label": label, "t_sample_s": t, "iterations": list(window),
             "budget": paper_budget(engine, t, window, mnist)}
    return {"cases": cases, "paper": paper, "settled_t_sample_s": SETTLED_T_SAMPLE_S, "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.path_budget --out docs/results/path_budget "
                          "--mnist ../shared/data/mnist"}


def _case(table: dict, label: str) -> dict:
    return next(c for c in table["cases"] if c["label"] == label)["budget"]


def _largest_own(budget: dict, n: int = 3) -> str:
    """The ``n`` largest own figures of a budget's stages and input writes (a cell's own is its write's), in words."""
    own = [(s["own_lateness"], s["name"]) for s in budget["stages"] if s["own_lateness"] is not None]
    own += [(w["own_lateness"], f"the {w['name'].replace('_', ' ')} cell") for w in budget["writes"][1:]
            if w["own_lateness"] is not None]
    return ", ".join(f"{name} {value:.3f}" for value, name in sorted(own, reverse=True)[:n])


def _inputs(budget: dict) -> str:
    return " / ".join(f"{w['nrmse']:.3f}" for w in budget["writes"][1:])


def summary_line(table: dict | None) -> str:
    """One sentence for the report: which stages make the last step's error at 1 ns and at 0.5 ns."""
    if table is None:
        return "no committed path budget (python -m cosim.circuit_training.path_budget)"
    one, half = _case(table, "last step, 1 ns"), _case(table, "last step, 0.5 ns")
    bare = _case(table, "last step, 0.5 ns, no neuron parasitics")
    line = {c: next(s for s in _case(table, c)["stages"] if s["name"] == "dw_line")["lateness"]
            for c in ("last step, 1 ns", "last step, 0.5 ns")}
    return (f"Stage budgets of the input-NRMSE study's last step (each stage at the sample points against the same run "
            f"at {table['settled_t_sample_s'] * 1e9:g} ns): at 1 ns the largest own lags are small ("
            f"{_largest_own(one)}) and add up along the path to {line['last step, 1 ns']:.3f} on the dw line and "
            f"{_inputs(one)} at the inputs; at 0.5 ns the largest are {_largest_own(half)} (line "
            f"{line['last step, 0.5 ns']:.3f}), and without the neuron's parasitics the inputs are still "
            f"{_inputs(bare)} (with them {_inputs(half)}): " + _who_sets_it(bare, half)
            + ". The paper's path at 1 ns on the ideal read lags in its op-amp subtractors: own lags up to "
            + _largest_own(table["paper"]["budget"], 2) + "; its inputs " + _inputs(table["paper"]["budget"])
            + " (docs/results/path_budget). Leaves out: " + "; ".join(table["leaves_out"]) + ".")


def _who_sets_it(bare: dict, half: dict) -> str:
    """Whether the neuron's parasitics or the feedback's own stages make most of the inputs' error at 0.5 ns: the
    inputs without the parasitics against with them."""
    share = max(w["nrmse"] for w in bare["writes"][1:]) / max(w["nrmse"] for w in half["writes"][1:])
    if share > 0.8:
        return "the feedback's own stages, not the neuron's parasitics, make most of the 0.5 ns error"
    return f"the neuron's parasitics make {100 * (1 - share):.0f} % of the 0.5 ns error"


def _figure(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def table_markdown(table: dict) -> str:
    """path_budget.md: the stages' lateness and own figures, then the writes, one column per case."""
    cases = table["cases"]
    columns = " | ".join(c["label"] for c in cases) + " |\n|---|" + "---|" * len(cases)
    names = list(dict.fromkeys(s["name"] for c in cases for s in c["budget"]["stages"]))
    out = ["# Where the steering writes' error is made: stage budgets (issue 19)\n",
           "Each case is a co-simulation of the input-NRMSE study (docs/results/input_nrmse: the complementary design "
           "point and its last step, inputs 300 and 400) run at its sample time and again at "
           f"{table['settled_t_sample_s'] * 1e9:g} ns per sample, with every stage of the feedback recorded "
           "(`dwcosim cosim --stage-budget`). Stages in signal order.\n",
           "**Lateness** of each stage: RMS(its value at the sample points - its settled value) over its settled "
           "range; it carries its inputs' lag, scaled by its slope. **Own**: what the stage adds to what its inputs "
           "bring (its DC transfer fitted on the settled run, applied to its inputs at the fast points); the fits' "
           "residuals on the settled runs are at most "
           f"{max(s['fit_residual'] or 0 for c in cases for s in c['budget']['stages']):.3f}. An own figure can exceed "
           "the lateness: the stage's output at the sample points is then not a function of its input there alone, "
           "and its departure from its static transfer partly undoes its input's lag.\n",
           "| stage (lateness / own) | " + columns]
    for name in names:
        cells = []
        for c in cases:
            s = next((s for s in c["budget"]["stages"] if s["name"] == name), None)
            cells.append("" if s is None else f"{s['lateness']:.3f} / {_figure(s['own_lateness'])}")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out.append("\nThe writes, over their analytic range: NRMSE (settling part, the write's own settling from what "
               "feeds it, static part):\n")
    out.append("| write | " + columns)
    for k, w in enumerate(cases[0]["budget"]["writes"]):
        cells = [f"{c['budget']['writes'][k]['nrmse']:.3f} ({c['budget']['writes'][k]['settling_nrmse']:.3f}, "
                 f"{_figure(c['budget']['writes'][k]['own_lateness'])}, {c['budget']['writes'][k]['static_nrmse']:.3f})"
                 for c in cases]
        out.append(f"| {w['name']} | " + " | ".join(cells) + " |")
    out.append("| the bias write from the circuit's y alone | "
               + " | ".join(f"{c['budget']['y_share_nrmse']:.3f}" for c in cases) + " |")
    out.append("")
    paper = table["paper"]
    b = paper["budget"]
    out += [f"The paper's path beside it: {paper['label']} (inputs and window as above, input_1 pixel 300 and "
            "input_2 pixel 400; its stages are the op-amp subtractors and Gilbert cells of sgd_feedback):", "",
            "| stage | lateness | own | stage | lateness | own |", "|---|---|---|---|---|---|"]
    half = (len(b["stages"]) + 1) // 2
    for left, right in zip(b["stages"][:half], b["stages"][half:] + [None]):
        cells = [f"{left['name']} | {left['lateness']:.3f} | {_figure(left['own_lateness'])}"]
        cells.append("| |" if right is None else
                     f"{right['name']} | {right['lateness']:.3f} | {_figure(right['own_lateness'])}")
        out.append("| " + " | ".join(cells) + " |")
    out += ["", "Its writes: " + "; ".join(
        f"{w['name']} {w['nrmse']:.3f} (settling {w['settling_nrmse']:.3f}, static {w['static_nrmse']:.3f})"
        for w in b["writes"]) + f"; the bias write from the circuit's y alone {b['y_share_nrmse']:.3f}.", ""]
    out.append("Leaves out: " + "; ".join(table["leaves_out"]) + ".\n")
    out.append(f"Regenerate: `{table['regenerate']}`\n")
    return "\n".join(out)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"path_budget.json": to_json(table) + "\n", "path_budget.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "path_budget.json and path_budget.md", path_budget, files)


if __name__ == "__main__":
    sys.exit(main())
