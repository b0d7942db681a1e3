"""Named-port wrappers: the measurement channel, the controller blocks, the port check."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain

from teleop_drake.diagrams.teleoperation import (
    TeleoperationConfig,
    four_channel_architecture,
)
from teleop_drake.systems.communication import AddMeasurementChannel
from teleop_drake.systems.controllers import CONTROLLER_INPUTS, AddFourChannelController
from teleop_drake.systems.ports import MakeNamedPortDiagram, unnamed_ports

from .test_communication import T, _expected, _run_counter_through


class _OnePort:
    """A channel's ``position`` block seen through port index 0 (as _run_counter_through wires)."""

    def __init__(self, channel):
        self.channel = channel

    def get_input_port(self, i):
        return self.channel.GetInputPort("position")

    def get_output_port(self, i):
        return self.channel.GetOutputPort("position")


@pytest.mark.parametrize("n", [0, 1, 3])
def test_measurement_channel_delays_exactly_n_samples(n):
    """Same timing as AddDelayLine (the counter reference of test_communication)."""
    ticks = n + 20
    z = _run_counter_through(
        lambda b: _OnePort(
            AddMeasurementChannel(b, n * T, T, "channel", signals=("position",))
        ),
        ticks,
    )
    np.testing.assert_array_equal(z, _expected(ticks, n))


def test_measurement_channel_blocks_are_named_for_the_signals_in_the_callers_diagram():
    builder = DiagramBuilder()
    channel = AddMeasurementChannel(builder, 0.1, T, "delay")
    assert sorted(channel.blocks) == ["force", "position"]
    for signal, block in channel.blocks.items():
        assert block.get_name() == f"delay_{signal}"
        assert channel.GetInputPort(signal).get_name() == "u"
        assert channel.GetOutputPort(signal).get_name() == "delayed_u"
        assert unnamed_ports(block) == []
    assert {s.get_name() for s in builder.GetSystems()} == {
        "delay_position",
        "delay_force",
    }
    with pytest.raises(ValueError, match="no signal 'velocity'"):
        channel.GetOutputPort("velocity")


def test_named_port_diagram_checks_sizes_and_unnamed_ports_finds_defaults():
    gain = MatrixGain(np.ones((1, 2)))
    assert unnamed_ports(gain) == ["input u0", "output y0"]
    with pytest.raises(ValueError, match="must add up to the size 2"):
        MakeNamedPortDiagram(gain, [("position", 1)], [("force", 1)], "bad")
    wrapped = MakeNamedPortDiagram(
        MatrixGain(np.ones((1, 2))),
        [("position", 1), ("velocity", 1)],
        [("force", 1)],
        "good",
    )
    assert unnamed_ports(wrapped) == []


@pytest.mark.parametrize("force_tau, feedthrough", [(2e-3, False), (0.0, True)])
def test_continuous_controller_has_feedthrough_only_where_its_channel_has(
    force_tau, feedthrough
):
    """(5.23): C6 = Cm − 1 is biproper; the 2 ms force filter makes it strictly proper.

    The position channel is biproper either way (the filtered PD), so a
    packed MIMO block would report feedthrough from every input.
    """
    arch = four_channel_architecture(TeleoperationConfig(force_filter_tau=force_tau))
    ctl = AddFourChannelController(
        DiagramBuilder(), arch, "master", None, "bilinear", "c"
    )
    assert [ctl.get_input_port(i).get_name() for i in range(4)] == list(
        CONTROLLER_INPUTS
    )
    out = ctl.GetOutputPort("command").get_index()
    assert ctl.HasDirectFeedthrough(ctl.GetInputPort("position").get_index(), out)
    assert (
        ctl.HasDirectFeedthrough(ctl.GetInputPort("force").get_index(), out)
        == feedthrough
    )


def test_sampled_controller_has_no_feedthrough():
    arch = four_channel_architecture(TeleoperationConfig())
    ctl = AddFourChannelController(DiagramBuilder(), arch, "slave", T, "bilinear", "c")
    assert not ctl.HasAnyDirectFeedthrough()
    assert ctl.GetSubsystemByName("law").time_period() == T
