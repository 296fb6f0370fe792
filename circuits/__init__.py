"""dwcosim's lower layer: block data, device constants, parameter schemas and netlist rendering.

Nothing here imports :mod:`cosim`; the co-simulation, engines and command line build on it.

- ``circuits.registry`` and ``circuits.blocks``: the registered circuit blocks (plain data);
- ``circuits.params``: parameter schemas and the one SPICE value formatter;
- ``circuits.render`` and ``circuits/templates``: Jinja2 netlist rendering;
- ``circuits.device`` and ``circuits.hardware``: the paper's device constants and its
  analytic equations (eqs 1, 3-9, 13-15);
- ``circuits.model_cards``: where the PTM 65 nm model cards are found;
- ``circuits.errors``: the project's one error tree.
"""

#: The dwcosim version (pyproject.toml reads it from here).
__version__ = "0.1.0"
