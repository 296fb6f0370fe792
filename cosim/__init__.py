"""dwcosim: circuit co-simulation of on-chip learning with domain-wall synapses.

Subpackages, by domain (the layers and their contract: docs/architecture.md):
- ``cosim.engines``: ngspice engines (shared library in worker processes, batch subprocess);
- ``cosim.characterize``: each registered block measured against its analytic model;
- ``cosim.sweep``: parameter sweeps and Monte-Carlo mismatch, local workers or Dask;
- ``cosim.training``: MNIST, the SGD reference, analytic streams, circuit-in-the-loop training;
- ``cosim.devices``: the domain-wall synapse model and its presets, the crossbar array solve;
- ``cosim.cosimulation``: the Fig. 7 harness, stimulus, waveform comparison, behavioural
  extraction, the SPICE closed loop;
- ``cosim.output``: atomic file writes, JSON, plots, the HTML report;
- ``cosim.cli`` and ``cosim.commands``: the ``dwcosim`` command line (parses and calls, nothing else).
"""

from circuits import __version__

__all__ = ["__version__"]
