"""Parameter sweeps and Monte-Carlo mismatch over registered targets (docs/sweeps.md).

- :mod:`cosim.sweep.spec`: the sweep specification (TOML / command line), validated up front;
- :mod:`cosim.sweep.targets`: what a point evaluates, and the registry of target kinds;
- :mod:`cosim.sweep.runner`: local process pool or Dask, content-addressed cache;
- :mod:`circuits.mismatch` (used here; in circuits so the training loop can use it too): Pelgrom mismatch applied to netlist text;
- :mod:`cosim.sweep.analysis`: result files, plots, statistics, best-point selection.
"""

from cosim.sweep.runner import LocalPool, run_sweep
from cosim.sweep.spec import SweepSpec, load_spec, spec_from_mapping
from cosim.sweep.targets import make_target, register_target_kind

__all__ = ["run_sweep", "LocalPool", "SweepSpec", "load_spec", "spec_from_mapping", "make_target",
           "register_target_kind"]
