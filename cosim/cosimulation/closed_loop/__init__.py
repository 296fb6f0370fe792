"""The closed loop fully in SPICE for a reduced network, and its Python twin (issue 7, part C).

A network of ``side x side`` downsampled inputs plus a bias and ``outputs`` output
nodes is one ngspice netlist: a crossbar of synapse subcircuits whose conductances
follow their own state nodes, one current neuron and one SGD feedback circuit per
output, and write paths that steer the feedback's write currents into the synapses'
heavy-metal layers, which move the states. The same network is trained by the Python
circuit-in-the-loop model (the extracted behaviour of the same neuron + feedback,
:mod:`cosim.cosimulation.behavioural`, and the device model :class:`cosim.devices.synapse.SynapseArray`)
with the same inputs, initial weights, sample order and scales; every weight's
trajectory is compared (NRMSE). Design and numbers: docs/closed_loop.md.

Timing of sample k (period T = t_read + t_write, t_write = t_pulse):

    [k T, k T + t_read)          read: x_k and Y_k applied (edge t_edge); the track-and-hold
                                 of every row current tracks; neuron and feedback settle;
                                 the write currents flow into dummy 100 Ohm loads.
    [k T + t_read, (k+1) T)      write: the track-and-hold holds I_read (the neuron, the
                                 feedback and hence the write currents stay at the values of
                                 the read); the write switches steer each write current into
                                 its synapse's heavy-metal R_write for t_pulse: the state
                                 moves by eq. 1 (dC = i / (di/dC)).

Sharding (``ClosedLoopConfig.shard``): with ideal input drivers the output columns do not
interact, so each column (its synapses, neuron and feedback copies) is its own netlist by
default; ``chunk_samples`` samples per transient, each starting from the previous one's
final states, with a checkpoint per shard after each (resumable runs).

The Python model does the same sequence: read z from the device state, y and the write
currents from the extracted DC behaviour at that z, one write pulse per synapse.
"""

from cosim.cosimulation.closed_loop.checkpoints import Checkpoints, ShardCheckpoint
from cosim.cosimulation.closed_loop.config import (FEEDBACK_STAGES, R_SWITCH_OFF_OHM, R_SWITCH_ON_OHM,
                                                   R_TRACK_OHM, SHARDS, SIDES, SPICE_OPTIONS, SYNAPSES,
                                                   TAU_TRACK_S, ClosedLoopConfig, Inputs, block_values,
                                                   builtin_images, check_spice_options, downsample,
                                                   extraction_spec, initial_weights, load_inputs)
from cosim.cosimulation.closed_loop.run import ClosedLoopResult, run, summary, trajectories_csv, write_outputs
from cosim.cosimulation.closed_loop.spice import (SpiceRun, SynapseCircuit, WindowRun, behavioural_synapse,
                                                  build_circuit, dw_synapse_circuit, make_synapse, run_spice,
                                                  simulate_window)
from cosim.cosimulation.closed_loop.twin import AnalyticCircuits, PythonRun, compare_trajectories, run_python

__all__ = ["FEEDBACK_STAGES", "R_SWITCH_OFF_OHM", "R_SWITCH_ON_OHM", "R_TRACK_OHM", "SIDES",
           "TAU_TRACK_S", "ClosedLoopConfig", "Inputs", "block_values", "builtin_images", "downsample",
           "extraction_spec", "initial_weights", "load_inputs", "ClosedLoopResult", "run", "summary",
           "trajectories_csv", "write_outputs", "SYNAPSES", "SpiceRun", "SynapseCircuit",
           "behavioural_synapse", "build_circuit", "dw_synapse_circuit", "make_synapse", "run_spice",
           "AnalyticCircuits", "PythonRun", "compare_trajectories", "run_python", "Checkpoints",
           "ShardCheckpoint", "SHARDS", "SPICE_OPTIONS", "check_spice_options", "WindowRun", "simulate_window"]
