"""Settling of the current neuron's y into N sgd_feedback copies (docs/closed_loop.md,
"Twin fidelity by size"): the cause of the twin's y error at 14 x 14.

One neuron, its outputs driving N feedback copies wired as the behavioural extraction wires
them (x = 0, Y = +1, every write pin into R_write), directly or through the y buffer
(``cosim.cosimulation.behavioural.y_buffer_cards``); one step of I_read from z0 to z1 at 1 ns.
Prints y at 5 ns after the step, at the closed loop's read (98 % of its 10 ns read phase)
and settled (40 ns). Run:
``python benchmarks/bench_y_fanout.py [--z0 -0.53] [--z1 0.95] [--macro] [--buffer] 6 13 49``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

T_STEP_S = 1e-9
T_EDGE_S = 0.1e-9


def deck(n_copies: int, z0: float, z1: float, macro: bool, buffer: bool) -> tuple[str, dict]:
    from circuits.hardware import HardwareModel
    from circuits.params import spice_number as sn
    from circuits.registry import get_block
    from circuits.render import instance_card, model_include, port_nets, render_subckt
    from cosim.cosimulation import behavioural as bh
    from cosim.cosimulation.closed_loop.config import ClosedLoopConfig, block_values
    from cosim.cosimulation.harness import FEEDBACK, R_WRITE_OHM
    from cosim.presets import CLOSED_LOOP_NEURON, NEURONS

    cfg = ClosedLoopConfig(opamp_macro=macro, y_buffer=buffer)
    nv, fv = block_values(cfg)
    neuron, fb = get_block(NEURONS[CLOSED_LOOP_NEURON]), get_block(FEEDBACK)
    i_per_z = float(HardwareModel(cfg.w_max_value).read_current_A(1.0))
    lines = [f"* y fan-out: neuron + {n_copies} sgd_feedback copies", f".include {model_include()}",
             render_subckt(neuron, nv, "neuron"), render_subckt(fb, fv, "feedback")]
    for block, values, tag in ((neuron, nv, "n"), (fb, fv, "f")):
        for port in block.port_list(values):
            if port.kind == "supply":
                lines.append(f"v{port.name}_{tag} {port.name}_{tag} 0 dc {sn(values[port.bias_param])}")
    i0, i1 = z0 * i_per_z, z1 * i_per_z
    lines.append(f"iread 0 iin pwl(0 {sn(i0)} {sn(T_STEP_S)} {sn(i0)} {sn(T_STEP_S + T_EDGE_S)} {sn(i1)})")
    nets = port_nets(neuron, nv, "n", {"outp": "yp", "outn": "yn"})
    nets[next(p.name for p in neuron.port_list(nv) if p.kind == "input")] = "iin"
    lines.append(instance_card("neuron", neuron, nv, "neuron", nets))
    y_nets = {"yp": "yp", "yn": "yn"}
    if buffer:
        lines += bh.y_buffer_header() + bh.y_buffer_cards("", "yp", "yn", "ypb", "ynb")
        y_nets = {"yp": "ypb", "yn": "ynb"}
    lines.append(f"vyt ytgt 0 dc {sn(fv['ytgt_scale_v'])}")
    for j in range(n_copies):
        rename = {**y_nets, "ytgt": "ytgt", "dw": f"dw_{j}", "wbias": f"wb_{j}"}
        for k in range(1, bh.INPUTS_PER_COPY + 1):
            rename[f"x{k}"], rename[f"w{k}"] = "0", f"w_{j}_{k}"
            lines.append(f"r_{j}_{k} w_{j}_{k} 0 {sn(R_WRITE_OHM)}")
        lines.append(f"r_{j}_b wb_{j} 0 {sn(R_WRITE_OHM)}")
        lines.append(instance_card(f"fb_{j}", fb, fv, "feedback", port_nets(fb, fv, "f", rename)))
    lines.append(".save v(yp) v(yn)")
    return "\n".join(lines) + "\n", {"y_scale_v": fv["y_scale_v"], "t_read_s": cfg.t_read_s}


def main() -> None:
    from circuits.netlist import Tran
    from cosim.engines import SharedEngine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("copies", type=int, nargs="+")
    ap.add_argument("--z0", type=float, default=-0.53)
    ap.add_argument("--z1", type=float, default=0.95)
    ap.add_argument("--macro", action="store_true", help="feedback op-amps as opamp_macro")
    ap.add_argument("--buffer", action="store_true", help="the copies see y through the y buffer")
    args = ap.parse_args()
    with SharedEngine() as engine:
        for n in args.copies:
            text, info = deck(n, args.z0, args.z1, args.macro, args.buffer)
            t0 = time.perf_counter()
            r = engine.run(text, [Tran(step_s=0.05e-9, stop_s=T_STEP_S + 40e-9, start_s=0.0, max_step_s=0.1e-9)],
                           timeout_s=900)
            t = np.asarray(r["time"])
            y = (np.asarray(r["v(yp)"]) - np.asarray(r["v(yn)"])) / info["y_scale_v"]

            def at(s: float) -> float:
                return float(np.interp(T_STEP_S + s, t, y))

            print(f"copies {n:4d}{' (buffered)' if args.buffer else ''}: z {args.z0:g} -> {args.z1:g}: "
                  f"y before {at(-0.5e-9):.5f}, +5 ns {at(5e-9):.5f}, read {at(0.98 * info['t_read_s']):.5f}, "
                  f"settled {at(40e-9 - 1e-12):.5f} ({time.perf_counter() - t0:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
