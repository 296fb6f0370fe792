"""Literals the blocks use instead of reading the golden stream at import (circuits never reads files
when a block is imported), checked against the committed stream."""

import json

from circuits.blocks.sgd_feedback import I_WRITE_PER_DW_0P5NS_A
from circuits.device import W_MAX_GOLDEN
from circuits.hardware import HardwareModel
from cosim.paths import golden_path


def test_w_max_literal_equals_the_golden_stream():
    assert W_MAX_GOLDEN == json.loads(golden_path().read_text())["w_max"]  # exactly: regenerate both together


def test_block_defaults_follow_the_literal():
    assert I_WRITE_PER_DW_0P5NS_A == HardwareModel(W_MAX_GOLDEN).i_write_A(1.0, "0.5ns")
