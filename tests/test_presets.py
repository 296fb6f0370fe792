"""The paper's run configurations live once (cosim.presets) and every command uses them."""

from cosim.commands.demo import DEMO_RUNS
from cosim.cosimulation.closed_loop import extraction_spec, ClosedLoopConfig
from cosim.cosimulation.harness import CosimConfig
from cosim.presets import CLOSED_LOOP_NEURON, NEURON_FOR_PULSE, PAPER_PULSE, PRESETS


def test_the_paper_pairings():
    assert dict(PAPER_PULSE) == {"voltage": "0.5ns", "current": "5ns"}
    assert dict(NEURON_FOR_PULSE) == {"0.5ns": "voltage", "5ns": "current"}
    assert (PRESETS["fig7b"].figure, PRESETS["fig7c"].figure) == ("Fig. 7(b)", "Fig. 7(c)")
    assert PRESETS["fig7b_settled"].sample_time_s == 200e-9 and PRESETS["fig7c"].sample_time_s == 5e-9


def test_cosim_closed_loop_and_demo_take_them_from_the_presets():
    for neuron, pulse in PAPER_PULSE.items():
        assert CosimConfig(neuron=neuron).pulse == pulse  # the default pulse is the paper's pairing
    for name, preset in PRESETS.items():
        config = CosimConfig.from_preset(preset)
        assert (config.neuron, config.pulse, config.t_sample_s) == (preset.neuron, preset.pulse, preset.sample_time_s)
    assert set(DEMO_RUNS) == set(PRESETS)
    assert extraction_spec(ClosedLoopConfig()).neuron == CLOSED_LOOP_NEURON == "current"
