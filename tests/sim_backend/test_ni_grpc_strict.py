"""The NI gRPC emulator is as strict as NI-DAQmx: a card's time, its buffer, its underflows,
its routes, what its DAC holds, and RPCs that fail where a card or a link can fail.

Driven by the unmodified nidaqmx client (1.7) over loopback. The references are NI-DAQmx's
documentation (C reference and Key Concepts, as documentation.help and ni.com publish them),
nidaqmx-python's error table (`nidaqmx.error_codes.DAQmxErrors`) and its gRPC interpreter
(`nidaqmx/_grpc_interpreter.py`), and HARDWARE.md for the PCI-6733.
"""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import grpc
import nidaqmx
import numpy as np
import pytest
from nidaqmx._stubs import nidaqmx_pb2, nidaqmx_pb2_grpc
from nidaqmx.constants import AcquisitionType, RegenerationMode
from nidaqmx.error_codes import DAQmxErrors
from nidaqmx.errors import DaqError, DaqWriteError, RpcError
from nidaqmx.stream_writers import AnalogMultiChannelWriter

from drivers.errors import ConfigError
from labrig.cli.emulate_cmd import serve_rig
from labrig.config import RigConfig, load_rig
from labrig.config.resolve import check_rig
from labrig.config.schema import FaultsConfig
from sim_backend.emulators import ni_grpc
from sim_backend.emulators.ni_grpc import RunningServer, serve
from sim_backend.faults import FaultPlan
from tests.labrig.emulation import rig_text

Card = tuple[RunningServer, nidaqmx.GrpcSessionOptions]


@contextmanager
def emulator(**kw: object) -> Iterator[Card]:
    with serve(port=0, **kw) as server:  # type: ignore[arg-type]
        channel = grpc.insecure_channel(server.target)
        try:
            yield server, nidaqmx.GrpcSessionOptions(channel, "")
        finally:
            channel.close()


@pytest.fixture
def card() -> Iterator[Card]:
    with emulator() as served:
        yield served


def ao_task(
    options: nidaqmx.GrpcSessionOptions,
    rate_hz: float,
    mode: AcquisitionType,
    samples: int,
    regenerate: bool = False,
    buffer: int | None = None,
    channel: str = "Dev1/ao0",
) -> nidaqmx.Task:
    task = nidaqmx.Task(grpc_options=options)
    task.ao_channels.add_ao_voltage_chan(channel, min_val=-10.0, max_val=10.0)
    task.timing.cfg_samp_clk_timing(rate_hz, sample_mode=mode, samps_per_chan=samples)
    task.out_stream.regen_mode = (
        RegenerationMode.ALLOW_REGENERATION
        if regenerate
        else RegenerationMode.DONT_ALLOW_REGENERATION
    )
    if buffer is not None:
        task.out_stream.output_buf_size = buffer
    return task


def write(task: nidaqmx.Task, samples_v: np.ndarray, timeout_s: float = 10.0) -> int:
    writer = AnalogMultiChannelWriter(task.out_stream, auto_start=False)
    return int(writer.write_many_sample(np.atleast_2d(samples_v), timeout=timeout_s))


def generated(task: nidaqmx.Task) -> int:
    return int(task.out_stream.total_samp_per_chan_generated)


# ---- the buffer ---------------------------------------------------------------------------
def test_a_write_past_a_full_buffer_fails_after_its_timeout_with_the_count_written(
    card: Card,
) -> None:
    """DAQmxWriteAnalogF64: "timeout: the amount of time to wait for this function to write
    all the samples … Otherwise, the function returns a timeout error and returns the number
    of samples actually written" (NI-DAQmx C Reference). The error is -200292
    SAMPLES_CAN_NOT_YET_BE_WRITTEN with samps_per_chan_written set (nidaqmx-python issue
    #154); NI's server sends the count as trailing metadata ``ni-samps-per-chan-written``,
    from which nidaqmx raises DaqWriteError. A task not started frees no room."""
    server, options = card
    with ao_task(options, 10_000.0, AcquisitionType.CONTINUOUS, 100, buffer=100) as task:
        with pytest.raises(DaqWriteError) as full:
            write(task, np.full(150, 1.0), timeout_s=0.5)
        assert full.value.error_code == DAQmxErrors.SAMPLES_CAN_NOT_YET_BE_WRITTEN == -200292
        assert full.value.samps_per_chan_written == 100
        assert "More space will free up" in str(full.value)
        assert server.calls("WriteAnalogF64")[-1].error_code == -200292
        task.start()  # the 100 that went in are generated, then the stream runs dry
        with pytest.raises(DaqError):
            task.wait_until_done(timeout=1.0)
    assert server.dac_recent_v("Dev1/ao0").size == 100


def test_a_write_into_a_full_buffer_waits_while_the_card_generates(card: Card) -> None:
    """NI-DAQmx Key Concepts, Write Status: "Space Available in Buffer = Total Samples per
    Channel Generated + buffer size − Current Write Position". On the virtual clock the card's
    time moves while the write waits, by exactly what makes room; what it generated is the
    DAC's record."""
    server, options = card
    with ao_task(options, 10_000.0, AcquisitionType.CONTINUOUS, 100, buffer=100) as task:
        write(task, np.full(100, 1.0))
        task.start()
        assert generated(task) == 0  # no client waited: no card time has passed
        assert write(task, np.full(60, 2.0), timeout_s=0.01) == 60  # 6 ms of card time
        assert generated(task) == 60
        with pytest.raises(DaqWriteError) as too_soon:  # 100 more need 10 ms: 5 ms is short
            write(task, np.full(100, 3.0), timeout_s=0.005)
        assert too_soon.value.samps_per_chan_written == 50
        assert generated(task) == 110
        task.stop()
    np.testing.assert_array_equal(server.dac_recent_v("Dev1/ao0"), [1.0] * 100 + [2.0] * 10)
    assert server.dac_v("Dev1/ao0") == 2.0


# ---- finite tasks take their time ---------------------------------------------------------
def test_a_wait_shorter_than_a_finite_task_fails_with_200560_and_the_task_goes_on(
    card: Card,
) -> None:
    """DAQmxWaitUntilTaskDone: "timeToWait: the maximum amount of time to wait … This function
    returns an error if the time elapses before the measurement or generation is complete"
    (NI-DAQmx C Reference): -200560 WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE. 1,000 samples at
    10 kS/s take 0.1 s: a 0.04 s wait leaves the card 400 samples in, still running."""
    server, options = card
    ramp_v = np.linspace(0.0, 9.99, 1000)
    with ao_task(options, 10_000.0, AcquisitionType.FINITE, 1000) as task:
        write(task, ramp_v)
        task.start()
        with pytest.raises(DaqError) as short:
            task.wait_until_done(timeout=0.04)
        assert short.value.error_code == DAQmxErrors.WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE
        assert generated(task) == 400
        assert server.dac_v("Dev1/ao0") == ramp_v[399]
        task.wait_until_done(timeout=0.07)  # the other 0.06 s
        assert generated(task) == 1000
    assert server.dac_v("Dev1/ao0") == ramp_v[-1]
    np.testing.assert_array_equal(server.dac_finite_v("Dev1/ao0"), ramp_v)


def test_a_continuous_regenerating_task_never_finishes_and_keeps_its_place(card: Card) -> None:
    """A continuous task is never done: WaitUntilTaskDone lets its timeout pass and fails with
    -200560 (NI-DAQmx C Reference, DAQmxWaitUntilTaskDone). Regeneration repeats the buffer
    ("Regeneration Mode": the same data generated again), so after 10.0005 s at 1 MS/s the
    DAC is at sample 499 of the 1,000-sample period, and ten million samples built no
    ten-million-sample array."""
    server, options = card
    period_v = np.linspace(0.0, 1.0, 1000)
    with ao_task(options, 1e6, AcquisitionType.CONTINUOUS, 1000, regenerate=True) as task:
        write(task, period_v)
        task.start()
        tracemalloc.start()
        try:
            with pytest.raises(DaqError) as never:
                task.wait_until_done(timeout=10.0005)
            peak_bytes = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert never.value.error_code == DAQmxErrors.WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE
        assert generated(task) == 10_000_500
        assert server.dac_v("Dev1/ao0") == period_v[499]
    assert peak_bytes < 16 * 2**20


def test_a_finished_finite_task_keeps_the_card_until_it_is_stopped(card: Card) -> None:
    """NI-DAQmx Key Concepts, "Running to Committed State": after every sample of a finite
    task is out, "the task is still in the Running state" until Stop Task. So it keeps its
    device reserved (another AO task on Dev1 fails to start with -50103
    PAL_RESOURCE_RESERVED) and cannot be started again (-200479); stopped, both can."""
    _, options = card
    with ao_task(options, 10_000.0, AcquisitionType.FINITE, 100) as first:
        write(first, np.full(100, 1.0))
        first.start()
        first.wait_until_done(timeout=1.0)
        with ao_task(options, 10_000.0, AcquisitionType.FINITE, 100, channel="Dev1/ao1") as other:
            write(other, np.full(100, 2.0))
            with pytest.raises(DaqError) as reserved:
                other.start()
            assert reserved.value.error_code == DAQmxErrors.PAL_RESOURCE_RESERVED == -50103
            with pytest.raises(DaqError) as running:
                first.start()
            assert running.value.error_code == -200479  # CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING
            first.stop()
            other.start()
            other.wait_until_done(timeout=1.0)
            other.stop()


def test_a_finite_read_that_started_its_task_gives_the_card_back(card: Card) -> None:
    """NI-DAQmx Key Concepts, "Transitioning the State Backwards": a finite read that started
    the task itself returns it to its state before the read once the last sample is read, so
    the card is free for the next task without a Stop Task."""
    _, options = card
    for _ in range(2):
        with nidaqmx.Task(grpc_options=options) as ai:
            ai.ai_channels.add_ai_voltage_chan("Dev2/ai0")
            ai.timing.cfg_samp_clk_timing(
                1_000.0, sample_mode=AcquisitionType.FINITE, samps_per_chan=10
            )
            assert len(ai.read(number_of_samples_per_channel=10)) == 10
            with nidaqmx.Task(grpc_options=options) as again:
                again.ai_channels.add_ai_voltage_chan("Dev2/ai1")
                again.timing.cfg_samp_clk_timing(
                    1_000.0, sample_mode=AcquisitionType.FINITE, samps_per_chan=10
                )
                again.start()  # Dev2's AI is free: the read gave it back
                again.stop()


def test_a_continuous_read_that_falls_a_buffer_behind_fails_with_200279(card: Card) -> None:
    """NI-DAQmx Key Concepts, "Buffer Overwrite": a continuous acquisition goes on into its
    circular buffer whether or not the program reads; samples not read in time are
    overwritten and the next read fails with -200279 SAMPLES_NO_LONGER_AVAILABLE. At 1 kS/s
    DAQmx's default buffer is 10,000 samples ("How Is Buffer Size Determined"): 12 s of card
    time (a finite AO task of 12,000 samples at 1 kS/s, waited for) leave the reader behind."""
    _, options = card
    with nidaqmx.Task(grpc_options=options) as ai:
        ai.ai_channels.add_ai_voltage_chan("Dev2/ai0")
        ai.timing.cfg_samp_clk_timing(1_000.0, sample_mode=AcquisitionType.CONTINUOUS)
        ai.start()
        assert len(ai.read(number_of_samples_per_channel=10)) == 10  # in time: fine
        with ao_task(options, 1_000.0, AcquisitionType.FINITE, 12_000) as ao:
            write(ao, np.zeros(12_000))
            ao.start()
            ao.wait_until_done(timeout=15.0)
            ao.stop()
        with pytest.raises(DaqError) as behind:
            ai.read(number_of_samples_per_channel=10)
        assert behind.value.error_code == DAQmxErrors.SAMPLES_NO_LONGER_AVAILABLE == -200279
        assert "overwritten" in str(behind.value)


# ---- underflow ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("onboard_only", "code"),
    [
        (False, DAQmxErrors.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES),  # -200290: host buffer
        (True, DAQmxErrors.OUTPUT_FIFO_UNDERFLOW),  # -200016: the on-board FIFO ran dry
    ],
)
def test_a_starved_stream_underflows_where_it_ran_dry_and_says_so_on_the_next_call(
    card: Card, onboard_only: bool, code: int
) -> None:
    """A non-regenerating task that runs out of samples stops with an underflow error, -200290
    (GenStoppedToPreventRegenOfOldSamples) from the host buffer or -200016 (OutputFIFOUnderflow)
    from on-board memory (HARDWARE.md; nidaqmx.error_codes.DAQmxErrors); DAQmx reports it on
    the task's next call. The DAC holds the last sample it generated."""
    server, options = card
    with ao_task(options, 1000.0, AcquisitionType.CONTINUOUS, 100, buffer=100) as task:
        task.ao_channels.all.ao_use_only_on_brd_mem = onboard_only
        write(task, np.linspace(1.0, 5.0, 100))
        task.start()
        with pytest.raises(DaqError) as ran_dry:
            task.wait_until_done(timeout=1.0)  # a continuous task: 1 s of card time passes
        assert ran_dry.value.error_code == code
        assert server.dac_v("Dev1/ao0") == 5.0
        assert server.sink.events[-1] == ("stop", task.name)  # type: ignore[attr-defined]


# ---- routes -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("signal", "terminal", "code"),
    [
        ("start_trig_output_term", "/Dev1/PFI1", -89136),
        ("start_trig_output_term", "/Dev1/PFI5", -89136),
        ("start_trig_output_term", "/Dev1/RTSI7", -89136),  # RTSI7: the timebase only
        ("samp_clk_output_term", "/Dev1/PFI2", -89136),
        ("samp_clk_output_term", "/Dev1/PFI6", -89136),
        ("start_trig_output_term", "/Dev1/PFI12", -89121),  # no such terminal
        ("start_trig_output_term", "/Dev1/PFI6", 0),
        ("start_trig_output_term", "/Dev1/RTSI3", 0),
        ("samp_clk_output_term", "/Dev1/PFI5", 0),
        ("samp_clk_output_term", "/Dev1/RTSI6", 0),
    ],
)
def test_exports_outside_the_6733_route_table_are_refused(
    card: Card, signal: str, terminal: str, code: int
) -> None:
    """PCI-6733 routes (NI's route data, HARDWARE.md; drivers.ni_products.PCI_6733): AO start
    trigger out to PFI6 or RTSI0-6, AO sample clock out to PFI5 or RTSI0-6. DAQmx refuses
    any other with -89136 ROUTE_NOT_SUPPORTED_BY_HW_ROUTING ("Specified route cannot be
    satisfied, because the hardware does not support it"), a terminal the card does not
    have with -89121."""
    _, options = card
    with ao_task(options, 10_000.0, AcquisitionType.FINITE, 10) as task:
        if code == 0:
            setattr(task.export_signals, signal, terminal)
            return
        with pytest.raises(DaqError) as refused:
            setattr(task.export_signals, signal, terminal)
        assert refused.value.error_code == code


def test_a_start_trigger_from_a_terminal_the_6733_cannot_route_is_refused(card: Card) -> None:
    """A digital-edge start trigger into the PCI-6733 may come from PFI0-9 or RTSI0-6
    (HARDWARE.md): RTSI7 is refused with -89136."""
    _, options = card
    with ao_task(options, 10_000.0, AcquisitionType.FINITE, 10) as task:
        task.triggers.start_trigger.cfg_dig_edge_start_trig("/Dev1/RTSI6")
        with pytest.raises(DaqError) as refused:
            task.triggers.start_trigger.cfg_dig_edge_start_trig("/Dev1/RTSI7")
        assert refused.value.error_code == DAQmxErrors.ROUTE_NOT_SUPPORTED_BY_HW_ROUTING


# ---- bad data -----------------------------------------------------------------------------
@pytest.mark.parametrize("bad_v", [np.nan, np.inf, -np.inf])
def test_a_nan_or_infinite_sample_is_refused_at_the_write(card: Card, bad_v: float) -> None:
    """DAQmx refuses a sample outside the channel's min..max with -200561 InvalidAODataWrite
    ("Attempted writing analog data that is too large or too small"); NaN and ±inf are never
    inside. Nothing of the write reaches the buffer (the start then finds it empty, -200462)."""
    server, options = card
    with ao_task(options, 10_000.0, AcquisitionType.FINITE, 3) as task:
        with pytest.raises(DaqError) as refused:
            write(task, np.array([0.0, bad_v, 1.0]))
        assert refused.value.error_code == -200561
        with pytest.raises(DaqError) as empty:
            task.start()
        assert empty.value.error_code == DAQmxErrors.OUTPUT_BUFFER_EMPTY
    assert server.dac_v("Dev1/ao0") == 0.0


def test_a_read_larger_than_the_input_buffer_is_refused(card: Card) -> None:
    """A continuous acquisition keeps at most its buffer (DAQmx's default for 1 kS/s is 10 kS;
    NI: "How Is Buffer Size Determined"): a read of 20,000 could only end after the card
    overwrote the first ones, which DAQmx reports as -200279 SAMPLES_NO_LONGER_AVAILABLE. The
    emulator says so at once."""
    _, options = card
    with nidaqmx.Task(grpc_options=options) as ai:
        ai.ai_channels.add_ai_voltage_chan("Dev2/ai0")
        ai.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
        with pytest.raises(DaqError) as refused:
            ai.read(number_of_samples_per_channel=20_000, timeout=30.0)
    assert refused.value.error_code == DAQmxErrors.SAMPLES_NO_LONGER_AVAILABLE


@pytest.mark.parametrize("mode", [AcquisitionType.CONTINUOUS, AcquisitionType.FINITE])
def test_a_read_of_2_to_the_31_samples_allocates_nothing(card: Card, mode: AcquisitionType) -> None:
    """A reply of 2^31 - 1 doubles (16 GiB) is far over what a gRPC client takes (4 MiB by
    default): the client gets RESOURCE_EXHAUSTED, as from NI's server, and the emulator
    never builds the array (its peak allocation stays small), whatever the task's buffer."""
    _, options = card
    with nidaqmx.Task(grpc_options=options) as ai:
        ai.ai_channels.add_ai_voltage_chan("Dev2/ai0")
        ai.timing.cfg_samp_clk_timing(1000.0, sample_mode=mode, samps_per_chan=2**31 - 1)
        stub = nidaqmx_pb2_grpc.NiDAQmxStub(options.grpc_channel)
        request = nidaqmx_pb2.ReadAnalogF64Request(
            task=ai._handle, num_samps_per_chan=2**31 - 1, timeout=1.0, array_size_in_samps=1
        )
        tracemalloc.start()
        try:
            with pytest.raises(grpc.RpcError) as refused:
                stub.ReadAnalogF64(request)
            peak_bytes = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    assert refused.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert peak_bytes < 64 * 2**20


# ---- the virtual clock --------------------------------------------------------------------
def test_a_single_threaded_writer_and_reader_never_deadlock_on_the_virtual_clock(
    card: Card,
) -> None:
    """One thread writes a stream write-ahead (the engine's way) and reads an AI card on the
    same clock: each AI read and each write into a full buffer lets the card's time pass, so
    the output keeps generating and the loop ends (NI-DAQmx Key Concepts: reads wait for the
    samples, writes for buffer space)."""
    server, options = card
    rate_hz, block = 100_000.0, 500
    with (
        ao_task(options, rate_hz, AcquisitionType.CONTINUOUS, 1000, buffer=1000) as ao,
        nidaqmx.Task(grpc_options=options) as ai,
    ):
        ai.ai_channels.add_ai_voltage_chan("Dev2/ai0")
        ai.timing.cfg_samp_clk_timing(rate_hz, sample_mode=AcquisitionType.CONTINUOUS)
        write(ao, np.zeros(1000))
        ao.start()
        ai.start()
        for k in range(40):
            write(ao, np.full(block, k / 10))  # waits for room when the buffer is full
            ai.read(number_of_samples_per_channel=block, timeout=1.0)
        assert generated(ao) == 40 * block  # the card's time: 40 reads of 5 ms
        ao.stop()
    # 1,000 written are still in the buffer: the DAC got as far as the block written 3rd last
    assert server.dac_v("Dev1/ao0") == pytest.approx(3.7)


def test_the_wall_clock_paces_the_card_realtime() -> None:
    """With ``realtime`` the card runs on the wall clock: a finite task of 0.1 s is never done
    sooner, and the count it reports is never ahead of the time that passed (both hold on any
    machine, however loaded)."""
    with (
        emulator(realtime=True) as (_, options),
        ao_task(options, 20_000.0, AcquisitionType.FINITE, 2000) as task,
    ):
        write(task, np.zeros(2000))
        started_s = time.monotonic()
        task.start()
        count = generated(task)
        assert count <= (time.monotonic() - started_s) * 20_000.0 + 1
        task.wait_until_done(timeout=10.0)
        assert time.monotonic() - started_s >= 0.1
        assert generated(task) == 2000


# ---- what the DAC holds -------------------------------------------------------------------
@pytest.mark.parametrize("how", ["stop", "clear while running"])
def test_the_dac_holds_the_last_sample_generated(card: Card, how: str) -> None:
    """HARDWARE.md (and NI-DAQmx "Initialized States"): AO "keeps the last value generated"
    after a stop; "aborting or clearing a running task stops the DAC where it is".
    The emulator's record says what the DAC holds, not what the client wrote."""
    server, options = card
    ramp_v = np.linspace(5.0, 0.0, 1001)[1:]  # a release from 5 V, 1000 samples at 100 kS/s
    task = ao_task(options, 100_000.0, AcquisitionType.FINITE, 1000)
    write(task, ramp_v)
    task.start()
    with pytest.raises(DaqError):
        task.wait_until_done(timeout=0.0042)  # 420 samples out
    if how == "stop":
        task.stop()
    task.close()
    assert server.dac_v("Dev1/ao0") == ramp_v[419]
    trace = server.dac_finite_v("Dev1/ao0")
    np.testing.assert_array_equal(trace, ramp_v[:420])
    assert np.all(np.diff(trace) <= 0)  # a release never steps up


# ---- RPC faults ---------------------------------------------------------------------------
def start_twice(options: nidaqmx.GrpcSessionOptions) -> tuple[nidaqmx.Task, BaseException]:
    task = ao_task(options, 10_000.0, AcquisitionType.FINITE, 10, regenerate=True)
    write(task, np.full(10, 1.0))
    task.start()
    task.stop()
    with pytest.raises((DaqError, RpcError)) as failed:
        task.start()
    return task, failed.value


def test_unavailable_once_fails_the_nth_call_before_it_acts() -> None:
    """A request lost on the link: gRPC UNAVAILABLE, which nidaqmx raises as RpcError
    (`_grpc_interpreter._handle_rpc_error`); the card never saw it, so the task did not
    start, and the next call goes through."""
    plan = FaultPlan(rpc_fault="StartTask", rpc_fault_call=2)
    with emulator(faults=plan) as (server, options):
        task, failed = start_twice(options)
        assert isinstance(failed, RpcError) and failed.rpc_code == grpc.StatusCode.UNAVAILABLE
        assert server.system.tasks[task.name].state == "idle"
        task.start()  # the third call: fine
        task.close()
        assert server.call_counts()["StartTask"] == 3


def test_a_daqmx_error_once_fails_the_nth_call_with_its_status() -> None:
    """A card that cannot be reached answers its DAQmx status (default -201003
    DEV_CANNOT_BE_ACCESSED), sent as NI's server sends any DAQmx error (ni-error metadata):
    nidaqmx raises DaqError with that code. The failed call did nothing."""
    plan = FaultPlan(rpc_fault="StartTask", rpc_fault_call=2, rpc_fault_kind="daqmx")
    with emulator(faults=plan) as (server, options):
        task, failed = start_twice(options)
        assert isinstance(failed, DaqError)
        assert failed.error_code == DAQmxErrors.DEV_CANNOT_BE_ACCESSED == -201003
        assert "Device cannot be accessed" in str(failed)
        assert server.system.tasks[task.name].state == "idle"
        task.close()


def test_a_reply_lost_on_the_link_leaves_what_the_card_did() -> None:
    """A link can fail after the request reached the card: the server did the call, the
    client hears UNAVAILABLE (gRPC: "the service is currently unavailable", a transient
    condition; the request's effect is unknown to the client). So the task runs though
    StartTask failed for the client, and a retry of the start is refused as DAQmx refuses a
    start of a running task (-200479)."""
    plan = FaultPlan(rpc_fault="StartTask", rpc_fault_kind="reply-lost")
    with emulator(faults=plan) as (server, options):
        task = ao_task(options, 10_000.0, AcquisitionType.FINITE, 100)
        write(task, np.full(100, 3.0))
        with pytest.raises(RpcError) as lost:
            task.start()
        assert lost.value.rpc_code == grpc.StatusCode.UNAVAILABLE
        assert server.system.tasks[task.name].state == "running"
        with pytest.raises(DaqError) as again:
            task.start()
        assert again.value.error_code == DAQmxErrors.CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING
        task.wait_until_done(timeout=1.0)
        assert server.dac_v("Dev1/ao0") == 3.0
        task.close()


def test_a_failed_write_wrote_nothing() -> None:
    """A DAQmx error on WriteAnalogF64 carries the count written, 0: nothing reached the
    buffer (DaqWriteError.samps_per_chan_written)."""
    plan = FaultPlan(rpc_fault="WriteAnalogF64", rpc_fault_kind="daqmx", rpc_fault_status=-200018)
    with (
        emulator(faults=plan) as (_, options),
        ao_task(options, 10_000.0, AcquisitionType.FINITE, 10) as task,
    ):
        with pytest.raises(DaqWriteError) as failed:
            write(task, np.full(10, 1.0))
        assert (failed.value.error_code, failed.value.samps_per_chan_written) == (-200018, 0)
        with pytest.raises(DaqError) as empty:
            task.start()
        assert empty.value.error_code == DAQmxErrors.OUTPUT_BUFFER_EMPTY


def test_a_link_gone_for_good_fails_that_call_and_every_later_one() -> None:
    """The link gone: the n-th call and every call after it, of any RPC, get UNAVAILABLE. The
    card goes on as it was: a task left running keeps what its DAC generated."""
    plan = FaultPlan(rpc_fault="StopTask", rpc_fault_kind="gone")
    with emulator(faults=plan) as (server, options):
        task = ao_task(options, 10_000.0, AcquisitionType.FINITE, 100)
        write(task, np.full(100, 3.0))
        task.start()
        name = task.name  # an RPC too: before the link goes
        with pytest.raises(RpcError) as gone:
            task.stop()
        assert gone.value.rpc_code == grpc.StatusCode.UNAVAILABLE
        for call in (task.close, lambda: nidaqmx.Task(grpc_options=options)):
            with pytest.raises(RpcError) as still_gone:
                call()
            assert still_gone.value.rpc_code == grpc.StatusCode.UNAVAILABLE
        assert server.system.tasks[name].state == "running"
        assert server.dac_v("Dev1/ao0") == 0.0  # no client waited: nothing generated yet


def test_the_rigs_faults_reach_the_emulator_that_labrig_emulate_serves(tmp_path: Path) -> None:
    """`[faults] rpc_fault*` in the rig config: `labrig emulate` (serve_rig, in process here)
    makes that RPC fail; a name that is no RPC is a one-line ConfigError."""
    rig = tmp_path / "rig.toml"
    text = rig_text("bench-emulated.toml", tmp_path)
    rig.write_text(text + '\n[faults]\nrpc_fault = "CfgSampClkTiming"\nrpc_fault_kind = "daqmx"\n')
    served = serve_rig(load_rig(rig), str(rig))
    try:
        channel = grpc.insecure_channel(served.server.target)
        options = nidaqmx.GrpcSessionOptions(channel, "")
        with pytest.raises(DaqError) as failed:
            ao_task(options, 1e6, AcquisitionType.FINITE, 10)
        assert failed.value.error_code == -201003
        channel.close()
    finally:
        served.close()
    rig.write_text(text + '\n[faults]\nrpc_fault = "WriteAnalogF65"\n')
    with pytest.raises(ConfigError, match="rpc_fault = 'WriteAnalogF65' is not an RPC"):
        serve_rig(load_rig(rig), str(rig))


def test_an_rpc_fault_without_the_emulated_server_is_refused() -> None:
    """An in-process bench has no NI gRPC server to fail: `config check` and `run` refuse
    the key in one line instead of ignoring it."""
    config = RigConfig(faults=FaultsConfig(rpc_fault="StartTask"))
    with pytest.raises(ConfigError, match=r"faults\.rpc_fault needs `labrig emulate`"):
        check_rig(config, "rig.toml")


def test_labrig_emulate_realtime_puts_the_cards_on_the_wall_clock(tmp_path: Path) -> None:
    """`labrig emulate --realtime` is the rig's sim.realtime: the bench and the cards both
    run on the wall clock."""
    rig = tmp_path / "rig.toml"
    rig.write_text(
        rig_text("bench-emulated.toml", tmp_path).replace("\n[sim]\n", "\n[sim]\nrealtime = true\n")
    )
    served = serve_rig(load_rig(rig), str(rig))
    try:
        assert served.server.system.clock.realtime and served.link.bench.realtime
    finally:
        served.close()


# ---- the call log -------------------------------------------------------------------------
def test_the_call_log_is_bounded_and_the_counts_are_not(monkeypatch: pytest.MonkeyPatch) -> None:
    """The log keeps the newest calls (a soak must not grow it); the per-RPC counts, what a
    benchmark counts RPCs with, cover every call since the server started."""
    monkeypatch.setattr(ni_grpc, "LOG_CALLS", 50)
    with (
        emulator() as (server, options),
        ao_task(options, 10_000.0, AcquisitionType.FINITE, 10) as task,
    ):
        for _ in range(60):
            task.timing.samp_clk_rate  # noqa: B018 -- a getter RPC per access
        assert len(server.log) == 50
        assert {c.rpc for c in server.log} == {"GetTimingAttributeDouble"}
        assert server.call_counts()["GetTimingAttributeDouble"] == 60


def test_the_call_log_keeps_the_data_of_the_newest_writes_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """What writes carried is kept for the newest ones (a bounded number of samples): a
    soak's log does not hold every sample it drove."""
    monkeypatch.setattr(ni_grpc, "LOG_DATA_SAMPLES", 250)
    with (
        emulator() as (server, options),
        ao_task(options, 10_000.0, AcquisitionType.CONTINUOUS, 100, buffer=1000) as task,
    ):
        for level_v in range(5):
            write(task, np.full(100, float(level_v)))
    kept = [c.data_v for c in server.calls("WriteAnalogF64")]
    assert [d is None for d in kept] == [True, True, True, False, False]
    assert kept[-1] is not None and kept[-1][0, 0] == 4.0


def test_on_the_bench_the_cards_time_is_the_benchs(tmp_path: Path) -> None:
    """Behind `labrig emulate` the SimBench generates the AO samples on its own clock; a
    client that waits on the card (here WaitUntilTaskDone on a release ramp) lets that clock
    run on, so the ramp takes its real duration and the bench's DAC ends where the
    emulator's record says (to one 16-bit step: the bench quantises)."""
    rig = tmp_path / "rig.toml"
    rig.write_text(rig_text("bench-emulated.toml", tmp_path))
    served = serve_rig(load_rig(rig), str(rig))
    channel = grpc.insecure_channel(served.server.target)
    try:
        options = nidaqmx.GrpcSessionOptions(channel, "")
        ramp_v = np.linspace(0.5, 0.0, 1000)  # from 0.5 V: the bench refuses a step to more
        with ao_task(options, 1e6, AcquisitionType.FINITE, 1000) as task:
            write(task, ramp_v)
            bench_s = served.link.bench.time_s
            task.start()
            with pytest.raises(DaqError) as short:
                task.wait_until_done(timeout=0.0004)
            assert short.value.error_code == -200560
            assert served.link.bench.time_s - bench_s == pytest.approx(0.0004)
            assert served.server.dac_v("Dev1/ao0") == ramp_v[399]
            task.wait_until_done(timeout=1.0)
        lsb_v = 20.0 / 2**16
        assert abs(served.link.bench.ao.hold_v[0] - served.server.dac_v("Dev1/ao0")) <= lsb_v
        assert served.server.dac_v("Dev1/ao0") == 0.0
    finally:
        channel.close()
        served.close()


def test_on_the_bench_a_starved_stream_underflows_while_a_client_waits(tmp_path: Path) -> None:
    """The same on the bench's clock: waiting on a continuous stream lets the bench run for
    the wait's timeout, past the samples written, and the task underflows (-200290) with
    the DAC holding the last sample generated (HARDWARE.md)."""
    rig = tmp_path / "rig.toml"
    rig.write_text(rig_text("bench-emulated.toml", tmp_path))
    served = serve_rig(load_rig(rig), str(rig))
    channel = grpc.insecure_channel(served.server.target)
    try:
        options = nidaqmx.GrpcSessionOptions(channel, "")
        with ao_task(options, 1e6, AcquisitionType.CONTINUOUS, 1000, buffer=1000) as task:
            write(task, np.linspace(0.0, 0.3, 1000))
            task.start()
            with pytest.raises(DaqError) as ran_dry:
                task.wait_until_done(timeout=0.01)
            assert (
                ran_dry.value.error_code == DAQmxErrors.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES
            )
        assert served.server.dac_v("Dev1/ao0") == pytest.approx(0.3)
        assert served.link.bench.ao.hold_v[0] == pytest.approx(0.3, abs=20.0 / 2**16)
    finally:
        channel.close()
        served.close()
