"""Figures drawn in a worker process (cosim.output.plotting.figures_in_background): the same files, written by
the time the block ends or the report reads them, errors raised, bad settings refused."""

import pytest

from circuits.errors import InputError
from cosim.output import plotting
from cosim.output.files import OutputError
from cosim.output.report import Section, render_html


def _figure(label: str):
    fig, ax = plotting.new_figure()
    ax.plot([0.0, 1.0, 2.0], [0.0, 1.0, 4.0], label=label)
    ax.set_xlabel(plotting.axis_label("time", "s", ax.xaxis))
    ax.legend()
    return fig


def test_background_figures_are_the_same_files_as_drawn_in_place(tmp_path):
    in_place = plotting.save_figure(_figure("y"), tmp_path / "a" / "fig.png", curves_csv=True)
    with plotting.figures_in_background(1):
        behind = plotting.save_figure(_figure("y"), tmp_path / "b" / "fig.png", curves_csv=True)
        plotting.figures_written()
        assert behind.is_file()  # written once figures_written returns, inside the block
    assert behind.read_bytes() == in_place.read_bytes()
    assert behind.with_suffix(".csv").read_text() == in_place.with_suffix(".csv").read_text()


def test_the_report_waits_for_the_figures_it_embeds(tmp_path):
    with plotting.figures_in_background(1):
        paths = [plotting.save_figure(_figure(str(k)), tmp_path / f"f{k}.png") for k in range(3)]
        page = render_html("t", [Section("s", figures=[(p, "c") for p in paths])])
    assert page.count("data:image/png;base64,") == 3


def test_a_figure_that_fails_in_the_worker_raises_when_the_block_ends(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="cannot write"):
        with plotting.figures_in_background(1):
            plotting.save_figure(_figure("y"), tmp_path / "file" / "fig.png")  # its directory is a file
    assert plotting._background is None


def test_an_error_in_the_block_leaves_no_pool_behind(tmp_path):
    with pytest.raises(RuntimeError, match="stop"):
        with plotting.figures_in_background(1):
            plotting.save_figure(_figure("y"), tmp_path / "fig.png")
            raise RuntimeError("stop")
    assert plotting._background is None


@pytest.mark.parametrize("value, workers", [("0", 0), ("2", 2), (" 1 ", 1)])
def test_the_worker_count_comes_from_the_environment(monkeypatch, value, workers):
    monkeypatch.setenv(plotting.FIGURE_WORKERS_ENV, value)
    assert plotting.figure_workers() == workers


@pytest.mark.parametrize("value", ["-1", "two", "9", "1.5"])
def test_a_bad_worker_count_is_refused_naming_the_variable(monkeypatch, value):
    monkeypatch.setenv(plotting.FIGURE_WORKERS_ENV, value)
    with pytest.raises(InputError, match=f"{plotting.FIGURE_WORKERS_ENV}: must be a whole number from 0 to 8"):
        plotting.figure_workers()


def test_the_demo_refuses_a_bad_worker_count_before_anything_runs(tmp_path, monkeypatch, capsys):
    from cosim.cli import main

    monkeypatch.setenv(plotting.FIGURE_WORKERS_ENV, "lots")
    assert main(["demo", "--out", str(tmp_path / "out")]) == 2
    assert plotting.FIGURE_WORKERS_ENV in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
