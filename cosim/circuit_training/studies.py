"""The command line of the studies that simulate before they write committed results (energy_levers,
row_switches): :func:`cosim.output.files.study_main` with one shared ngspice engine for the computation."""

from __future__ import annotations

MNIST_HELP = "MNIST directory (default $MNIST_DIR or the cache; else the golden stream only)"


def engine_study_main(argv, module: str, doc: str, outputs: str, compute, files,
                      mnist_help: str | None = MNIST_HELP) -> int:
    """``python -m <module>``: ``compute(engine, mnist, log)`` on a SharedEngine, then ``files(table)`` written;
    ``mnist_help`` None: a study that reads no MNIST has no ``--mnist``."""
    from cosim.engines import SharedEngine
    from cosim.output.files import study_main

    def with_engine(mnist, log):
        with SharedEngine() as engine:
            return compute(engine, mnist, log=log)

    return study_main(argv, f"python -m {module}", doc.split("\n\n")[0], outputs, mnist_help, with_engine, files)
