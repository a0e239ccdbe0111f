"""NI6733Output through the real nidaqmx gRPC client, against the emulator on loopback."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import grpc
import nidaqmx
import numpy as np
import pytest
from nidaqmx.error_codes import DAQmxErrors
from nidaqmx.errors import DaqError

from drivers import (
    ConfigError,
    DeviceFault,
    DriverError,
    DriverUnavailable,
    LimitError,
    OutputLevelUnknown,
    OutputMode,
    OutputSetup,
    level_state,
)
from drivers.ni6733 import NI6733Output
from drivers.nidaqmx_session import FAULT_CODES, NOT_FOUND
from drivers.types import HeldLevel
from sim_backend.emulators.ni_grpc import INJECTED_UNAVAILABLE, RunningServer, serve
from sim_backend.emulators.ni_sink import AoBlock, RecordingSink
from sim_backend.faults import FaultPlan

RATE_HZ = 100_000.0


@pytest.fixture
def server() -> Iterator[RunningServer]:
    running = serve(port=0)
    yield running
    running.stop()


@pytest.fixture
def ao(server: RunningServer) -> Iterator[NI6733Output]:
    output = NI6733Output("Dev1", grpc_target=server.target)
    yield output
    output.close()


def sink(server: RunningServer) -> RecordingSink:
    assert isinstance(server.sink, RecordingSink)
    return server.sink


def finite(channels: tuple[str, ...], n: int, **kw: Any) -> OutputSetup:
    return OutputSetup(channels, RATE_HZ, OutputMode.FINITE, samples_per_channel=n, **kw)


def continuous(channels: tuple[str, ...], **kw: Any) -> OutputSetup:
    return OutputSetup(channels, RATE_HZ, OutputMode.CONTINUOUS, **kw)


def last_task(server: RunningServer) -> str:
    return server.calls("CreateTask")[-1].task


def let_the_card_run(ao: NI6733Output, seconds: float, ends: str = "-200560") -> None:
    """The emulated card's time passes only while a client waits on it (its virtual clock,
    docs/ni-grpc-emulator.md): a wait on a continuous task, which never finishes, times out
    after ``seconds`` of card time (DAQmx -200560), or ends with the fault the card met."""
    with pytest.raises(DriverError, match=ends):
        ao.wait_until_done(timeout_s=seconds)


def ramp_block(server: RunningServer) -> AoBlock:
    """What the last task (the ramp to 0 V) generated, in one block."""
    (block,) = [b for b in sink(server).blocks if b.task == last_task(server)]
    return block


# ---- identity ----------------------------------------------------------------------------
def test_info_and_limits_come_from_the_card(ao: NI6733Output, server: RunningServer) -> None:
    assert ao.info.model == "PCI-6733"
    assert ao.info.serial == "1A6733"
    assert ao.info.address == f"Dev1 via NI gRPC Device Server at {server.target}"
    assert ao.limits.channels == tuple(f"ao{i}" for i in range(8))
    assert (ao.limits.min_v, ao.limits.max_v, ao.limits.resolution_bits) == (-10.0, 10.0, 16)
    assert (ao.limits.max_rate_hz, ao.limits.buffer_samples) == (1e6, 16_384)


def test_a_card_that_is_not_a_6733_is_refused(server: RunningServer) -> None:
    with pytest.raises(DriverError, match="the device is a PCI-6251, not an NI 6733"):
        NI6733Output("Dev2", grpc_target=server.target)


def test_without_ni_daqmx_a_local_output_is_unavailable(no_local_ni_daqmx: None) -> None:
    with pytest.raises(DriverUnavailable) as unavailable:
        NI6733Output("Dev1")
    assert str(unavailable.value) == NOT_FOUND
    assert "\n" not in NOT_FOUND


def test_importing_the_driver_does_not_import_nidaqmx() -> None:
    code = "import sys, drivers.ni6733; print('nidaqmx' in sys.modules, 'grpc' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ---- output ------------------------------------------------------------------------------
def test_finite_multichannel_output(ao: NI6733Output, server: RunningServer) -> None:
    data = np.array([np.linspace(0.0, 5.0, 100), np.linspace(0.0, -3.0, 100)])
    ao.configure(finite(("ao0", "ao3"), 100))
    ao.write(data)
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    assert ao.samples_generated == 100

    task = last_task(server)
    (block,) = [b for b in sink(server).blocks if b.task == task]
    assert block.channels == ("Dev1/ao0", "Dev1/ao3")
    np.testing.assert_array_equal(block.samples_v, data)
    (chan,) = [c for c in server.calls("CreateAOVoltageChan") if c.task == task]
    assert (chan.channel, chan.min_v, chan.max_v) == ("Dev1/ao0,Dev1/ao3", -10.0, 10.0)
    (timing,) = [c for c in server.calls("CfgSampClkTiming") if c.task == task]
    assert (timing.rate_hz, timing.sample_mode, timing.samples_per_channel) == (
        RATE_HZ,
        "finite",
        100,
    )
    (regen,) = [c for c in server.calls("SetWriteAttributeInt32") if c.task == task]
    assert regen.regeneration is False
    assert server.calls("SetBufferAttributeUInt32")[-1].samples_per_channel == 100
    assert not server.calls("CfgDigEdgeStartTrig")
    assert server.unimplemented == []


def test_single_channel_accepts_a_flat_array(ao: NI6733Output, server: RunningServer) -> None:
    ao.configure(finite(("ao5",), 3))
    ao.write(np.array([1.0, 2.0, 3.0]))
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    np.testing.assert_array_equal(sink(server).output_v("Dev1/ao5")[:3], [1.0, 2.0, 3.0])


def test_finite_regeneration_keeps_a_short_period_on_board(
    ao: NI6733Output, server: RunningServer
) -> None:
    period = np.linspace(0.0, 2.0, 100, endpoint=False)
    ao.configure(finite(("ao1",), 1000, regeneration=True))
    ao.write(period[:60])
    ao.write(period[60:])  # a period may come in pieces: written to DAQmx in one at start
    ao.start()
    ao.wait_until_done(timeout_s=1.0)

    task = last_task(server)
    np.testing.assert_array_equal(sink(server).output_v("Dev1/ao1")[:1000], np.tile(period, 10))
    (write,) = [c for c in server.calls("WriteAnalogF64") if c.task == task]
    assert write.samples_per_channel == 100
    assert [c.samples_per_channel for c in server.calls("SetBufferAttributeUInt32")] == [100]
    (onboard,) = server.calls("SetChanAttributeBool")
    assert (onboard.attribute, onboard.value) == (0x183A, True)
    (regen,) = server.calls("SetWriteAttributeInt32")
    assert regen.regeneration is True


def test_a_period_longer_than_the_fifo_regenerates_from_host_memory(
    ao: NI6733Output, server: RunningServer
) -> None:
    ao.configure(continuous(("ao0", "ao1"), regeneration=True))
    ao.write(np.zeros((2, 8_193)))  # 16,386 samples: one pair more than the FIFO holds
    ao.start()
    ao.stop()
    (onboard,) = server.calls("SetChanAttributeBool")
    assert onboard.value is False


def test_continuous_regeneration_repeats_until_stop(
    ao: NI6733Output, server: RunningServer
) -> None:
    period = np.concatenate([np.linspace(0.0, 4.0, 90), np.linspace(4.0, 1.0, 10)])
    ao.configure(continuous(("ao2",), regeneration=True))
    ao.write(period)
    ao.start()
    task = last_task(server)
    assert task in sink(server).repeating
    with pytest.raises(DriverError, match="regenerating task's period is fixed at start"):
        ao.write(period)
    let_the_card_run(ao, 0.00195)  # 195 samples: the period's 95th, 4 - 3 * 4/9 V, is out last
    ao.stop()
    assert sink(server).events[-1] == ("stop", task)
    held_v = 4.0 - 3.0 * 4 / 9
    assert ao.held_levels["ao2"] == HeldLevel.exactly(server.dac_v("Dev1/ao2"))
    assert server.dac_v("Dev1/ao2") == pytest.approx(held_v, abs=1e-12)
    ao.drive_idle(max_slew_v_per_s=1e4)  # from there, at 1 MS/s: 10 mV a sample
    ramp = ramp_block(server).samples_v[0]
    assert_ramp(ramp, held_v, 0.01)
    assert len(ramp) == 267  # the fewest 10 mV steps from 2.67 V
    assert server.dac_v("Dev1/ao2") == 0.0


def test_continuous_stream_is_fed_and_counted(ao: NI6733Output, server: RunningServer) -> None:
    ao.configure(continuous(("ao0",), samples_per_channel=1000))
    ao.write(np.full(500, 1.0))
    ao.start()
    ao.write(np.full(500, 2.0))  # fills the 1000-sample buffer
    assert ao.samples_generated == 0
    ao.write(np.full(500, 3.0))  # waits for the card to generate 500, making room
    assert ao.samples_generated == 500
    ao.stop()
    np.testing.assert_array_equal(sink(server).output_v("Dev1/ao0"), np.full(500, 1.0))
    assert ao.held_levels["ao0"] == HeldLevel.exactly(1.0) and server.dac_v("Dev1/ao0") == 1.0
    assert server.calls("SetBufferAttributeUInt32")[-1].samples_per_channel == 1000


def test_restart_without_configure(ao: NI6733Output, server: RunningServer) -> None:
    ao.configure(finite(("ao0",), 2))
    for level_v in (1.0, 2.0):
        ao.write(np.full(2, level_v))
        ao.start()
        ao.wait_until_done(timeout_s=1.0)
    np.testing.assert_array_equal(sink(server).output_v("Dev1/ao0"), [1.0, 1.0, 2.0, 2.0])


# ---- triggers ----------------------------------------------------------------------------
def test_start_trigger_arms_the_output(ao: NI6733Output, server: RunningServer) -> None:
    ao.configure(finite(("ao0",), 4, start_trigger="/Dev1/PFI0"))
    ao.write(np.arange(4.0))
    ao.start()
    assert sink(server).blocks == []
    with pytest.raises(DriverError, match=r"waiting up to 0\.01 s.*-200560") as waited:
        ao.wait_until_done(timeout_s=0.01)
    assert "\n" not in str(waited.value)
    assert server.fire_trigger("/Dev1/PFI0") == 1
    ao.wait_until_done(timeout_s=1.0)
    np.testing.assert_array_equal(sink(server).output_v("Dev1/ao0"), np.arange(4.0))
    (trigger,) = server.calls("CfgDigEdgeStartTrig")
    assert trigger.terminal == "/Dev1/PFI0"


def test_exported_start_trigger_and_sample_clock(server: RunningServer) -> None:
    with NI6733Output("Dev1", grpc_target=server.target, export_start_trigger="/Dev1/PFI6") as ao:
        ao.configure(finite(("ao0",), 2))
        ao.configure(finite(("ao0",), 2, export_start_trigger="/Dev1/RTSI0"))
        ao.configure(finite(("ao0",), 2, export_sample_clock="/Dev1/PFI5"))
        ao.write(np.array([3.0, 0.0]))
        ao.start()
        ao.wait_until_done(timeout_s=1.0)
    exports = [(c.attribute, c.terminal) for c in server.calls("SetExportedSignalAttributeString")]
    start_trig, samp_clk = 0x0584, 0x1663
    assert exports == [
        (start_trig, "/Dev1/PFI6"),  # the constructor's default
        (start_trig, "/Dev1/RTSI0"),  # a setup's own
        (start_trig, "/Dev1/PFI6"),
        (samp_clk, "/Dev1/PFI5"),
    ]  # and none for the idle ramp of close: it must not trigger the sensor


@pytest.mark.parametrize(
    ("setup", "refusal"),
    [
        (
            finite(("ao0",), 2, export_start_trigger="/Dev1/PFI1"),
            "cannot export its ao/StartTrigger to /Dev1/PFI1; allowed: PFI6, RTSI0, RTSI1, "
            "RTSI2, RTSI3, RTSI4, RTSI5, RTSI6",
        ),
        (
            finite(("ao0",), 2, export_sample_clock="/Dev1/PFI2"),
            "cannot export its ao/SampleClock to /Dev1/PFI2; allowed: PFI5, RTSI0",
        ),
        (
            finite(("ao0",), 2, export_start_trigger="/Dev1/RTSI7"),  # the timebase's line
            "cannot export its ao/StartTrigger to /Dev1/RTSI7",
        ),
        (finite(("ao0",), 2, start_trigger="/Dev1/PFI10"), "cannot take a start trigger from"),
    ],
)
def test_routes_the_card_cannot_make_are_refused_before_any_rpc(
    ao: NI6733Output, server: RunningServer, setup: OutputSetup, refusal: str
) -> None:
    """PCI-6733 routes (NI's route data, comedi's ni_routing tables for this card; HARDWARE.md):
    the AO start trigger exports to PFI6 or RTSI0-6, the sample clock to PFI5 or RTSI0-6."""
    calls_before = len(server.log)
    with pytest.raises(ConfigError, match=re.escape(refusal)) as refused:
        ao.configure(setup)
    assert "\n" not in str(refused.value)
    assert len(server.log) == calls_before


def test_a_default_export_the_card_cannot_make_is_refused_at_construction(
    server: RunningServer,
) -> None:
    with pytest.raises(ConfigError, match="allowed: PFI6, RTSI0"):
        NI6733Output("Dev1", grpc_target=server.target, export_start_trigger="/Dev1/PFI1")
    assert server.log == []


# ---- the safe state ----------------------------------------------------------------------
def assert_ramp(samples_v: np.ndarray, from_v: float, max_step_v: float) -> None:
    path = np.concatenate([[from_v], samples_v])
    assert np.max(np.abs(np.diff(path))) <= max_step_v + 1e-12  # V; float rounding only
    assert samples_v[-1] == 0.0


def test_drive_idle_ramps_every_channel_within_the_slew(
    ao: NI6733Output, server: RunningServer
) -> None:
    ao.configure(finite(("ao0", "ao1"), 2))
    ao.write(np.array([[0.0, 8.0], [0.0, -2.0]]))
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    ao.configure(finite(("ao4",), 2))  # another task, other channels: ao0/ao1 still hold
    ao.write(np.array([0.0, 5.0]))
    ao.start()
    ao.wait_until_done(timeout_s=1.0)

    slew_v_per_s = 2e4
    ao.drive_idle(max_slew_v_per_s=slew_v_per_s)
    ramp = sink(server).blocks[-1]
    assert ramp.channels == ("Dev1/ao0", "Dev1/ao1", "Dev1/ao4")
    step_v = slew_v_per_s / ramp.rate_hz
    for row, held_v in zip(ramp.samples_v, (8.0, -2.0, 5.0), strict=True):
        assert_ramp(row, held_v, step_v)
    ramp_task = last_task(server)
    assert server.calls("ClearTask")[-1].task == ramp_task  # a short task, gone after
    ao.drive_idle(max_slew_v_per_s=slew_v_per_s)  # everything at 0 V: nothing more to output
    assert sink(server).blocks[-1] is ramp


def test_a_slow_release_runs_at_the_full_rate_in_writes_grpc_can_carry(
    ao: NI6733Output, server: RunningServer
) -> None:
    channels = tuple(f"ao{i}" for i in range(8))
    ao.configure(finite(channels, 2))
    ao.write(np.full((8, 2), 10.0))
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    writes_before = len(server.calls("WriteAnalogF64"))
    ao.drive_idle(max_slew_v_per_s=100.0)  # 10 V at 100 V/s: 0.1 s, 10^5 samples a channel
    ramp = sink(server).blocks[-1]
    assert ramp.rate_hz == 1e6  # the release's rate, whatever its length (release_rate_hz)
    assert ramp.samples_v.shape == (8, 100_000)
    for row in ramp.samples_v:
        assert_ramp(row, 10.0, 100.0 / 1e6)
    # 6.4 MB of samples: over gRPC's 4 MiB message limit in one write, so in four
    assert len(server.calls("WriteAnalogF64")) - writes_before == 4


def test_drive_idle_after_a_stopped_stream_starts_from_the_last_sample_out(
    ao: NI6733Output, server: RunningServer
) -> None:
    ao.configure(continuous(("ao0",)))
    ao.write(np.linspace(0.0, 6.0, 301))  # 20 mV a sample
    ao.start()
    let_the_card_run(ao, 0.002)  # 200 of the 301 samples out: 3.98 V, not the 6 V written
    ao.drive_idle(max_slew_v_per_s=1e5)
    assert_ramp(ramp_block(server).samples_v[0], 3.98, 1e5 / 1e6)
    assert server.dac_v("Dev1/ao0") == 0.0


def test_close_ramps_to_zero_and_is_safe_twice(server: RunningServer) -> None:
    ao = NI6733Output("Dev1", grpc_target=server.target, idle_slew_v_per_s=5e4)
    ao.configure(continuous(("ao7",), regeneration=True))
    ao.write(np.full(10, -4.0))
    ao.start()
    let_the_card_run(ao, 0.001)
    ao.close()
    ao.close()
    assert_ramp(ramp_block(server).samples_v[0], -4.0, 5e4 / 1e6)
    assert server.dac_v("Dev1/ao7") == 0.0
    assert server.system.tasks == {}  # every task cleared
    with pytest.raises(DriverError, match="closed"):
        ao.configure(finite(("ao0",), 2))


def test_leaving_the_block_on_an_exception_still_ramps(server: RunningServer) -> None:
    with pytest.raises(RuntimeError), NI6733Output("Dev1", grpc_target=server.target) as ao:
        ao.configure(continuous(("ao3",)))
        ao.write(np.full(100, 2.0))
        ao.start()
        let_the_card_run(ao, 0.0005)
        assert server.dac_v("Dev1/ao3") == 2.0
        raise RuntimeError("the sequence failed")
    assert server.dac_v("Dev1/ao3") == 0.0
    assert server.system.tasks == {}


# ---- refusals ----------------------------------------------------------------------------
def test_out_of_range_samples_are_refused_before_any_rpc(
    ao: NI6733Output, server: RunningServer
) -> None:
    ao.configure(finite(("ao0",), 3))
    calls_before = len(server.log)
    with pytest.raises(LimitError, match=r"10\.5 V is outside the output range"):
        ao.write(np.array([0.0, 10.5, 1.0]))
    assert len(server.log) == calls_before
    assert sink(server).blocks == []


def test_unknown_channel_and_excess_rate_are_refused_before_any_rpc(
    ao: NI6733Output, server: RunningServer
) -> None:
    calls_before = len(server.log)
    with pytest.raises(LimitError, match="ao8"):
        ao.configure(finite(("ao8",), 2))
    with pytest.raises(LimitError, match="outside"):
        ao.configure(OutputSetup(("ao0",), 2e6))
    with pytest.raises(LimitError, match="samples_per_channel >= 2"):
        ao.configure(finite(("ao0",), 1))
    assert len(server.log) == calls_before


def test_a_rate_the_card_cannot_clock_exactly_is_refused(
    ao: NI6733Output, server: RunningServer
) -> None:
    with pytest.raises(LimitError, match="cannot clock 300000 Hz exactly"):
        ao.configure(OutputSetup(("ao0",), 300_000.0, OutputMode.CONTINUOUS))
    assert server.system.tasks == {}  # the half-configured task was released


def test_the_server_refusal_arrives_as_daq_error_with_its_code(server: RunningServer) -> None:
    """Bypassing the driver's check, the raw client meets the server's own range check."""
    options = nidaqmx.GrpcSessionOptions(grpc.insecure_channel(server.target), "")
    with nidaqmx.Task(grpc_options=options) as task:
        task.ao_channels.add_ao_voltage_chan("Dev1/ao0", min_val=-10.0, max_val=10.0)
        task.timing.cfg_samp_clk_timing(RATE_HZ, samps_per_chan=2)
        with pytest.raises(DaqError) as refused:
            task.write([0.0, 10.5])
    assert refused.value.error_code == -200561
    assert sink(server).blocks == []


def test_server_refusals_map_to_driver_errors(ao: NI6733Output, server: RunningServer) -> None:
    with pytest.raises(DriverError) as refused:  # a line the card has, on a card that is not
        ao.configure(finite(("ao0",), 4, start_trigger="/Dev9/PFI0"))
    message = str(refused.value)
    assert "\n" not in message
    assert message.startswith(f"NI 6733 Dev1/ao0 (gRPC {server.target}): configuring")
    assert "Source terminal to be routed could not be found" in message
    assert message.endswith("(DAQmx -89120)")
    assert server.system.tasks == {}


def test_underflow_is_a_device_fault_and_the_ramp_still_runs(
    ao: NI6733Output, server: RunningServer
) -> None:
    ao.configure(continuous(("ao0",)))
    ao.write(np.full(100, 3.0))
    ao.start()
    let_the_card_run(ao, 0.002, ends="-200290")  # it runs dry after 100 samples
    with pytest.raises(DeviceFault, match="-200290"):
        ao.write(np.full(100, 3.0))
    ao.drive_idle(max_slew_v_per_s=1e5)  # the fault was reported: not raised twice
    assert_ramp(ramp_block(server).samples_v[0], 3.0, 0.1)
    assert server.dac_v("Dev1/ao0") == 0.0


def test_an_unnoticed_underflow_is_raised_after_the_ramp(
    ao: NI6733Output, server: RunningServer
) -> None:
    ao.configure(continuous(("ao0",)))
    ao.write(np.full(100, 3.0))
    ao.start()
    let_the_card_run(ao, 0.0005)
    server.underflow(last_task(server))  # as if the host had stopped feeding it
    with pytest.raises(DeviceFault, match="stopping failed"):
        ao.drive_idle(max_slew_v_per_s=1e5)
    assert server.dac_v("Dev1/ao0") == 0.0


def test_server_stopped_mid_task_is_one_line_driver_error(server: RunningServer) -> None:
    ao = NI6733Output("Dev1", grpc_target=server.target)
    ao.configure(continuous(("ao0",)))
    ao.write(np.full(100, 1.0))
    ao.start()
    server.stop()
    with pytest.raises(DriverError) as lost:
        ao.write(np.full(100, 1.0))
    message = str(lost.value)
    assert "\n" not in message
    assert message.startswith(f"NI 6733 Dev1/ao0 (gRPC {server.target}): writing samples failed")
    assert "NI gRPC Device Server did not answer" in message
    with pytest.raises(DriverError, match="stopping failed"):
        ao.close()  # the ramp cannot run: say so, once
    ao.close()


# ---- what the card holds: never a guess (issue 12, bugs 1-4) ------------------------------
def faulty(rpc: str, call: int = 1, kind: str = "unavailable", status: int = -201003) -> Any:
    """An emulator on which the ``call``-th ``rpc`` fails (docs/ni-grpc-emulator.md)."""
    plan = FaultPlan(rpc_fault=rpc, rpc_fault_call=call, rpc_fault_kind=kind)
    return serve(port=0, faults=dataclasses.replace(plan, rpc_fault_status=status))


def drive_to(ao: NI6733Output, server: RunningServer, level_v: float) -> None:
    """A stream from 0 V up to ``level_v`` and on, still running, the DAC at ``level_v``."""
    ao.configure(continuous(("ao0",)))
    ao.write(np.concatenate([np.linspace(0.0, level_v, 101), np.full(400, level_v)]))
    ao.start()
    let_the_card_run(ao, 0.002)
    assert server.dac_v("Dev1/ao0") == level_v


def finite_trace(server: RunningServer) -> np.ndarray:
    """Every sample the ramps (finite tasks) generated on ao0, from the emulator's record."""
    return server.dac_finite_v("Dev1/ao0")


def test_the_level_spans_a_running_task_and_is_exact_once_its_count_is_read(
    ao: NI6733Output, server: RunningServer
) -> None:
    assert ao.held_levels == dict.fromkeys(ao.limits.channels, HeldLevel.exactly(0.0))
    ao.configure(continuous(("ao2",)))
    ao.write(np.linspace(1.0, 4.0, 301))
    assert ao.held_levels["ao2"] == HeldLevel.exactly(0.0)  # written, not started: not out
    ao.start()
    assert ao.held_levels["ao2"] == HeldLevel(0.0, 4.0)  # the level before, up to the written
    ao.write(np.full(100, -1.0))  # waits for 100 to go out: the 301-sample buffer was full
    assert ao.held_levels["ao2"] == HeldLevel(-1.0, 4.0)
    let_the_card_run(ao, 0.001)
    ao.stop()
    assert (
        ao.held_levels["ao2"]
        == HeldLevel.exactly(2.99)
        == HeldLevel.exactly(server.dac_v("Dev1/ao2"))
    )  # the 200th sample out; the emulator's own record agrees


def test_a_clear_that_fails_once_leaves_the_card_free_for_the_next_drive(tmp_path: Path) -> None:
    """A finished task keeps its card reserved until it is stopped ("Running to Committed
    State", NI-DAQmx Key Concepts), and nidaqmx drops a task whose clear failed. So the
    release's task is stopped before its clear: a clear lost once leaves no task holding
    Dev1, and the next drive starts (else every later start: -50103, resource reserved)."""
    with faulty("ClearTask", kind="daqmx") as server:
        ao = NI6733Output("Dev1", grpc_target=server.target, state_dir=tmp_path)
        drive_to(ao, server, 5.0)
        ao.drive_idle(max_slew_v_per_s=2.5e5)  # its ramp task's clear fails
        assert server.calls("ClearTask")[0].error_code == -201003
        assert ao.held_levels["ao0"] == HeldLevel.exactly(0.0) and server.dac_v("Dev1/ao0") == 0.0
        drive_to(ao, server, 3.0)
        ao.close()
        assert server.dac_v("Dev1/ao0") == 0.0


def test_a_count_that_cannot_be_read_keeps_the_task_and_a_later_read_learns_the_level() -> None:
    """Bug 1: a failed read after stop must not leave the driver believing 0 V."""
    with faulty("GetWriteAttributeUInt64") as server:
        ao = NI6733Output("Dev1", grpc_target=server.target)
        drive_to(ao, server, 5.0)
        with pytest.raises(DriverError, match="reading the samples generated failed"):
            ao.stop()
        assert ao.held_levels["ao0"] == HeldLevel(0.0, 5.0)  # not a guess: all it may be
        ao.drive_idle(max_slew_v_per_s=2.5e5)  # reads the count again, then releases
        assert ao.held_levels["ao0"] == HeldLevel.exactly(0.0)
        assert server.dac_v("Dev1/ao0") == 0.0
        assert_ramp(finite_trace(server), 5.0, 0.25)
        ao.close()


def test_a_count_never_read_is_unknown_and_not_ramped_from_a_guess(tmp_path: Path) -> None:
    with faulty("GetWriteAttributeUInt64", kind="gone") as server:
        ao = NI6733Output("Dev1", grpc_target=server.target, state_dir=tmp_path)
        drive_to(ao, server, 5.0)
        with pytest.raises(OutputLevelUnknown) as unknown:
            ao.drive_idle(max_slew_v_per_s=2.5e5)
        message = str(unknown.value)
        assert "failed: NI gRPC Device Server did not answer" in message  # its last try
        assert message.endswith("output level UNKNOWN (last known 0…5 V): check the bench")
        assert "\n" not in message
        assert unknown.value.levels == {"ao0": HeldLevel(0.0, 5.0)}
        assert server.dac_v("Dev1/ao0") == 5.0 and len(finite_trace(server)) == 0
        with pytest.raises(OutputLevelUnknown):
            ao.close()
        on_record = level_state.LevelState(
            ao.level_file,
            ao.limits.channels,
            HeldLevel(-10.0, 10.0),
        )
        assert on_record.load()["ao0"] == HeldLevel(0.0, 5.0)  # what the next process reads


def test_a_known_level_the_link_lost_before_the_release_is_held_not_unknown() -> None:
    with faulty("CreateTask", call=2, kind="gone") as server:  # the ramp's task
        ao = NI6733Output("Dev1", grpc_target=server.target)
        drive_to(ao, server, 5.0)
        with pytest.raises(DriverError, match="creating the task failed") as failed:
            ao.drive_idle(max_slew_v_per_s=2.5e5)
        assert not isinstance(failed.value, OutputLevelUnknown)
        assert ao.held_levels["ao0"] == HeldLevel.exactly(5.0)  # where it is, as the DAC says
        assert server.dac_v("Dev1/ao0") == 5.0
        with pytest.raises(DriverError):
            ao.close()


def test_a_write_cut_short_is_counted_with_the_samples_it_wrote(
    ao: NI6733Output, server: RunningServer
) -> None:
    """DAQmxWriteAnalogF64 that times out returns -200292 and the samples per channel it
    wrote (NI-DAQmx C Reference, DAQmxWriteAnalogF64: sampsPerChanWritten). At 2 S/s a
    block of 30 into a full 30-sample buffer needs 15 s of room; the write's 10 s give 20."""
    ao.configure(OutputSetup(("ao0",), 2.0, OutputMode.CONTINUOUS, samples_per_channel=30))
    ao.write(np.full(30, 1.0))
    ao.start()
    with pytest.raises(DriverError, match="-200292"):
        ao.write(np.full(30, 2.0))  # 20 of them went in
    ao.write(np.full(10, 3.0))  # waits 5 s for room: 30 ones out, 20 twos and 10 threes in
    let_the_card_run(ao, 12.5)  # 25 more out: the 55th is the 5th three
    ao.stop()
    assert (
        ao.held_levels["ao0"]
        == HeldLevel.exactly(3.0)
        == HeldLevel.exactly(server.dac_v("Dev1/ao0"))
    )  # counted as the whole block, the 55th would have been a two


@dataclass
class CardThatStalls(RecordingSink):
    """A sink with its own clock (docs/ni-grpc-emulator.md, `AoSink.generated`) on which
    the ``stall``-th task started stops generating after ``after`` samples: its
    WaitUntilTaskDone times out (-200560) with the DAC left mid-way."""

    stall: int = 2
    after: int = 0
    started: list[str] = field(default_factory=list)
    written: dict[str, int] = field(default_factory=dict)
    out: dict[str, int] = field(default_factory=dict)

    def start(self, task: str, channels: tuple[str, ...], rate_hz: float, repeat: bool) -> None:
        super().start(task, channels, rate_hz, repeat)
        self.started.append(task)
        self.written[task] = self.out[task] = 0

    def write(
        self, task: str, channels: tuple[str, ...], rate_hz: float, samples_v: np.ndarray
    ) -> None:
        super().write(task, channels, rate_hz, samples_v)
        self.written[task] += samples_v.shape[1]

    def generated(self, task: str) -> int:
        return self.out[task]

    def advance(self, task: str, samples: int) -> None:
        stalls = len(self.started) == self.stall and self.started[-1] == task
        cap = min(self.written[task], self.after if stalls else self.written[task])
        self.out[task] = min(self.out[task] + samples, cap)


def test_an_interrupted_ramp_resumes_from_where_the_dac_stopped() -> None:
    """Bug 2: the retry's first sample must not step back up to the ramp's start level."""
    card = CardThatStalls(stall=2, after=12)  # task 1 drives to 5 V, task 2 is the ramp
    with serve(port=0, sink=card) as server:
        ao = NI6733Output("Dev1", grpc_target=server.target)
        ao.configure(finite(("ao0",), 2))
        ao.write(np.array([5.0, 5.0]))
        ao.start()
        ao.wait_until_done(timeout_s=1.0)
        ao.drive_idle(max_slew_v_per_s=2.5e5)  # 20 steps of 0.25 V; the first ramp stops at 2 V
        trace = finite_trace(server)
        np.testing.assert_allclose(trace[:2], [5.0, 5.0])  # the drive, a finite task too
        np.testing.assert_allclose(trace[2:14], np.arange(4.75, 1.9, -0.25))  # cut short
        assert_ramp(trace[14:], 2.0, 0.25)  # resumed from 2 V, never from 5 V
        assert server.dac_v("Dev1/ao0") == 0.0 and ao.held_levels["ao0"].at_zero
        assert len(card.started) == 3  # the drive, the ramp cut short, the resumed one
        ao.close()


@pytest.mark.parametrize("kind", ["unavailable", "daqmx"])
@pytest.mark.parametrize(
    ("rpc", "call"),
    [
        ("StopTask", 1),  # the drive's stop: the task may still run
        ("GetWriteAttributeUInt64", 1),  # its count
        ("CreateTask", 2),  # the ramp's task
        ("CfgSampClkTiming", 2),
        ("WriteAnalogF64", 2),
        ("StartTask", 2),
        ("WaitUntilTaskDone", 2),  # the ramp's (the first let the drive run)
        ("ClearTask", 1),
    ],
)
def test_after_a_one_shot_fault_the_release_reaches_a_confirmed_0_v(
    rpc: str, call: int, kind: str
) -> None:
    with faulty(rpc, call, kind) as server:
        ao = NI6733Output("Dev1", grpc_target=server.target)
        drive_to(ao, server, 5.0)
        ao.drive_idle(max_slew_v_per_s=2.5e5)
        injected = (INJECTED_UNAVAILABLE, -201003)
        assert [c.error_code in injected for c in server.calls(rpc)].count(True) == 1
        assert server.dac_v("Dev1/ao0") == 0.0 and ao.held_levels["ao0"].at_zero
        assert_ramp(finite_trace(server), 5.0, 0.25)  # steps down only, from 5 V
        ao.close()


@pytest.mark.parametrize("code", sorted(FAULT_CODES))
def test_every_underflow_on_stop_is_a_device_fault_and_the_ramp_still_runs(code: int) -> None:
    """Bug 4: -200016 on stop was a DriverError that skipped the ramp."""
    with faulty("StopTask", kind="daqmx", status=code) as server:
        ao = NI6733Output("Dev1", grpc_target=server.target)
        drive_to(ao, server, 5.0)
        with pytest.raises(DeviceFault, match=f"stopping failed.*DAQmx {code}"):
            ao.drive_idle(max_slew_v_per_s=2.5e5)  # raised after the release
        assert server.dac_v("Dev1/ao0") == 0.0
        ao.close()


def test_the_fault_codes_are_every_output_underflow_nidaqmx_lists() -> None:
    """nidaqmx.error_codes.DAQmxErrors: the generation stopped for want of data, or an
    output buffer overflowed during generation."""
    names = {e.name for e in DAQmxErrors if e.value in FAULT_CODES}
    assert names == {
        "OUTPUT_FIFO_UNDERFLOW",
        "DAC_UNDERFLOW",
        "GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES",
        "GEN_STOPPED_TO_PREVENT_INTERMEDIATE_BUFFER_REGEN_OF_OLD_SAMPLES",
        "SCRIPT_DATA_UNDERFLOW",
        "OUTPUT_FIFO_UNDERFLOW_2",
        "DEV_ONBOARD_MEM_OVERFLOW_DURING_HW_TIMED_NON_BUFFERED_GEN",
    }
    output_side = [
        e.name
        for e in DAQmxErrors
        if ("UNDERFLOW" in e.name or "GEN_STOPPED" in e.name)
        and not e.name.startswith(("INPUT_", "PAL_", "OVERRUN_UNDERFLOW_CONFIG"))
    ]
    assert set(output_side) <= names


def test_the_release_is_fine_enough_for_the_drives_own_edge(
    ao: NI6733Output, server: RunningServer
) -> None:
    """Bug 3: from 5 V the old release was [2.5, 0.0] at 100 kS/s, two 50 V steps at the
    SPA. At 0.25 V a sample (the drive's return edge at 1 MS/s) it is 20 samples."""
    ao.configure(finite(("ao0",), 2))
    ao.write(np.array([5.0, 5.0]))
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    ao.drive_idle(max_slew_v_per_s=2.5e5)
    ramp = ramp_block(server)
    assert ramp.rate_hz == 1e6
    np.testing.assert_allclose(ramp.samples_v[0], np.arange(4.75, -0.1, -0.25), atol=1e-12)


def test_a_level_confirmed_before_the_process_died_is_released_once_measured(
    server: RunningServer, tmp_path: Path
) -> None:
    """The card may have been power-cycled since (to 0 V): the next process does not trust a
    non-zero level on file, but one measured and recorded at the bench (docs/safety.md)."""
    first = NI6733Output("Dev1", grpc_target=server.target, state_dir=tmp_path)
    first.configure(finite(("ao1",), 2))
    first.write(np.array([3.0, 3.0]))
    first.start()
    first.wait_until_done(timeout_s=1.0)  # confirmed: 3 V; then the process dies
    kill(first)
    second = NI6733Output("Dev1", grpc_target=server.target, state_dir=tmp_path)
    assert second.held_levels["ao1"] == HeldLevel(0.0, 3.0)  # UNKNOWN
    with pytest.raises(OutputLevelUnknown):
        second.close()  # nothing ramped from a guess; the lock goes with it
    assert level_state.main([str(second.level_file), "ao1=3.0"]) == 0  # measured at the BNC
    third = NI6733Output("Dev1", grpc_target=server.target, state_dir=tmp_path)
    assert third.held_levels["ao1"] == HeldLevel.exactly(3.0)
    third.drive_idle(max_slew_v_per_s=2.5e5)
    assert_ramp(ramp_block(server).samples_v[0], 3.0, 0.25)
    assert server.dac_v("Dev1/ao1") == 0.0
    third.close()


def kill(ao: NI6733Output) -> None:
    """What kill -9 of the process that has ``ao`` open leaves: its connection drops, the
    system drops its lock; the card and the level file stay as they are."""
    ao._session.close()
    ao._lock.release()


def test_a_process_that_died_while_driving_leaves_the_next_an_unknown_level(
    server: RunningServer, tmp_path: Path
) -> None:
    first = NI6733Output("Dev1", grpc_target=server.target, state_dir=tmp_path)
    drive_to(first, server, 5.0)
    kill(first)  # while driving
    second = NI6733Output("Dev1", grpc_target=server.target, state_dir=tmp_path)
    assert second.held_levels["ao0"] == HeldLevel(0.0, 5.0)
    ramps_before = len(finite_trace(server))
    with pytest.raises(OutputLevelUnknown) as unknown:
        second.drive_idle(max_slew_v_per_s=2.5e5)
    assert "(level file " in str(unknown.value)  # where to clear it, after measuring
    assert len(finite_trace(server)) == ramps_before  # nothing written from a guess
    with pytest.raises(OutputLevelUnknown):
        second.close()
