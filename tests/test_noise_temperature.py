"""The column's thermal noise is at the temperature the circuits run at (``--temp``), not always at 27 C.

Exact checks: 4kTG scales as T (kelvin) and the front end's e_n term does not; the co-simulation takes the
engine's temperature (AtConditions, a sweep's point engine) and refuses a read path set to another; training's
read noise takes the run's --temp. Tolerance 1e-12 relative (the same formula).
"""

import math

import pytest

from circuits.conditions import ZERO_C_K, Conditions
from circuits.device import BOLTZMANN_J_PER_K
from circuits.errors import InputError
from cosim.circuit_training.read_noise import TrainingReadNoise
from cosim.cli import build_parser
from cosim.commands.training import _read_noise_option
from cosim.cosimulation import harness
from cosim.cosimulation.read_path import ReadPath, build_read_path, noise_density_A2_per_Hz
from cosim.engines.conditions import AtConditions
from cosim.training.streams import load_golden, slice_stream

HOT_C = 85.0
RATIO = (HOT_C + ZERO_C_K) / (27.0 + ZERO_C_K)


class _NamedEngine:
    """Stands for an engine where only its wrapping matters (nothing is simulated)."""

    name = "stand-in"


@pytest.fixture(scope="module")
def window():
    return slice_stream(load_golden(), 0, 6)


def test_thermal_part_scales_with_the_temperature_and_the_front_end_noise_does_not():
    g_col = 7.0
    assert noise_density_A2_per_Hz(g_col, "direct", None, temp_K=HOT_C + ZERO_C_K) == pytest.approx(
        4 * BOLTZMANN_J_PER_K * (HOT_C + ZERO_C_K) * g_col, rel=1e-12)
    e_n = 1e-9
    cold = noise_density_A2_per_Hz(g_col, "ideal_virtual_ground", None, e_n)
    hot = noise_density_A2_per_Hz(g_col, "ideal_virtual_ground", None, e_n, temp_K=HOT_C + ZERO_C_K)
    thermal = noise_density_A2_per_Hz(g_col, "direct", None)
    assert hot - cold == pytest.approx(thermal * (RATIO - 1), rel=1e-9)


def test_the_read_path_builds_its_noise_at_its_temperature(window, tmp_path):
    def density(temp_C: float) -> float:
        read = ReadPath("norton", noise=True, front_end="ideal_virtual_ground", temp_C=temp_C)
        notes = build_read_path(read, "current", window, 1e-9, 0.05e-9, tmp_path).notes["noise_model"]
        assert notes["temp_C"] == temp_C
        return notes["density_A2_per_Hz"]

    assert density(HOT_C) / density(27.0) == pytest.approx(RATIO, rel=1e-12)
    with pytest.raises(InputError) as err:
        ReadPath("norton", temp_C=200.0)
    assert err.value.field == "temp_C" and "125" in str(err.value)


def test_the_harness_takes_the_engines_temperature_and_refuses_another():
    config = harness.CosimConfig(neuron="current", stop=6, read=ReadPath("norton", noise=True))
    hot = AtConditions(_NamedEngine(), Conditions(HOT_C))
    assert harness.at_engine_temperature(config, hot).read.temp_C == HOT_C
    assert harness.at_engine_temperature(config, _NamedEngine()) is config  # no conditions: 27 C, as ngspice
    set_apart = harness.CosimConfig(neuron="current", stop=6, read=ReadPath("norton", noise=True, temp_C=60.0))
    with pytest.raises(InputError) as err:
        harness.at_engine_temperature(set_apart, hot)
    assert err.value.field == "temp_C" and "85" in str(err.value) and "60" in str(err.value)
    with pytest.raises(InputError):
        harness.at_engine_temperature(set_apart, _NamedEngine())
    assert harness.at_engine_temperature(set_apart, AtConditions(_NamedEngine(), Conditions(60.0))) is set_apart


def test_leaves_out_names_the_temperature_of_what_it_leaves_at_27_C():
    cool = ReadPath("norton", noise=True, front_end="virtual_ground").idealisations("current")
    hot = ReadPath("norton", noise=True, front_end="virtual_ground", temp_C=HOT_C).idealisations("current")
    assert not any("27 C" in s and "e_n" in s for s in cool)
    assert any(f"thermal noise at {HOT_C:g} C" in s and "e_n as measured or given for 27 C" in s for s in hot)
    for left in (cool, hot):  # the cells are at 27 C whatever the circuits' temperature
        assert any("as at 27 C" in s for s in left)
    bound = ReadPath("norton", noise=True, front_end="ideal_virtual_ground", temp_C=HOT_C).idealisations("current")
    assert not any("e_n as measured" in s for s in bound)  # the noiseless bound has no e_n to be at 27 C


def test_cosim_at_a_temperature_runs_its_noise_there(window, shared_engine):
    config = harness.CosimConfig(neuron="current", stop=6,
                                 read=ReadPath("norton", noise=True, front_end="ideal_virtual_ground"))
    cool = harness.run(config, shared_engine, stream=window)
    hot = harness.run(config, AtConditions(shared_engine, Conditions(HOT_C)), stream=window)
    assert hot.config.read.temp_C == HOT_C and cool.config.read.temp_C == 27.0
    ratio = hot.read_path["noise_model"]["density_A2_per_Hz"] / cool.read_path["noise_model"]["density_A2_per_Hz"]
    assert ratio == pytest.approx(RATIO, rel=1e-12)
    assert harness.results_dict(hot)["read_path"]["noise_model"]["temp_C"] == HOT_C


def test_training_read_noise_is_at_the_runs_temperature():
    w_max = 21.54
    cool = TrainingReadNoise(0.3, 1e-9, "current_opfree", "ideal_virtual_ground")
    hot = TrainingReadNoise(0.3, 1e-9, "current_opfree", "ideal_virtual_ground", temp_C=HOT_C)
    assert hot.sigma_z_at_zero_weights(w_max) == pytest.approx(
        cool.sigma_z_at_zero_weights(w_max) * math.sqrt(RATIO), rel=1e-12)
    described = hot.describe(w_max)
    assert described["temp_C"] == HOT_C and "temp_C" not in cool.describe(w_max)
    args = build_parser().parse_args(["train", "--hardware", "circuits", "--read-noise", "--temp", "85"])
    assert _read_noise_option(args).temp_C == HOT_C
    args = build_parser().parse_args(["train", "--hardware", "circuits", "--read-noise"])
    assert _read_noise_option(args).temp_C == 27.0
