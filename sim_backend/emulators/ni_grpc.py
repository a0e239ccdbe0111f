# ruff: noqa: N802 -- the handlers carry the RPC names of the NiDAQmx service
"""An NI gRPC Device Server subset on loopback: the unmodified nidaqmx client drives it.

Service ``nidaqmx_grpc.NiDAQmx`` (the protobuf that ships inside nidaqmx as ``_stubs``),
implemented for the calls the labrig drivers make and the attribute getters nidaqmx makes on
the way; every other RPC answers UNIMPLEMENTED and is noted in `RunningServer.unimplemented`.
A DAQmx error goes out the way NI's server sends it: status UNKNOWN, the extended error info
as details, the code in trailing metadata ``ni-error``; nidaqmx raises ``DaqError`` from it.

Usage (tests, SimBench)::

    server = serve(port=0, sink=my_sink)
    channel = grpc.insecure_channel(f"127.0.0.1:{server.port}")
    ...
    server.stop()

Everything the server did is in ``server.log``: one `Call` per RPC, failed ones included
(the newest `LOG_CALLS`), and ``server.call_counts()`` counts every RPC since it started.
What the emulated DACs hold and generated: ``server.dac_v("Dev1/ao0")`` and its traces.
A `FaultPlan`'s ``rpc_fault*`` makes one RPC fail at its n-th call. See docs/ni-grpc-emulator.md.
"""

from __future__ import annotations

import threading
from collections import Counter, deque
from collections.abc import Callable
from concurrent import futures
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Self

import grpc
import numpy as np

from sim_backend.emulators import ni_status as st
from sim_backend.emulators.ni_model import (
    CONTINUOUS,
    FINITE,
    PCI_6251,
    PCI_6733,
    CardSpec,
    NiSystem,
    Task,
)
from sim_backend.emulators.ni_sink import (
    AiSource,
    AoSink,
    DioLines,
    RecordingLines,
    RecordingSink,
    SilentSource,
)
from sim_backend.emulators.ni_status import DaqmxStatus
from sim_backend.emulators.ni_timing import VirtualClock, WallClock
from sim_backend.faults import NO_FAULTS, FaultPlan

SERVICE = "nidaqmx_grpc.NiDAQmx"
LOG_CALLS = 10_000  # the call log keeps the newest calls ...
LOG_DATA_SAMPLES = 4_000_000  # ... and the data of the newest writes, this many samples in all
INJECTED_UNAVAILABLE = -2  # `Call.error_code` of a call a FaultPlan made fail UNAVAILABLE
REPLY_TOO_LARGE = -3  # `Call.error_code` of a read whose reply gRPC could not deliver
MAX_MESSAGE_BYTES = 4 * 1024 * 1024  # a gRPC channel's default receive limit (the client's)
DRIVER_VERSION = (24, 5, 0)  # what GetSystemInfoAttributeUInt32 reports as NI-DAQmx version

# DAQmx values on the wire (nidaqmx.constants).
_SAMPLE_MODES = {10178: FINITE, 10123: CONTINUOUS}
_ALLOW_REGENERATION, _DONT_ALLOW_REGENERATION = 10097, 10158
_CHAN_TYPE = {"ao": 10102, "ai": 10100, "do": 10153, "di": 10151}
_CHAN_PER_LINE = 0
_VOLTS = 10348
_USAGE_VOLTAGE = 10322
_GROUP_BY_CHANNEL = 0
_EXPORTED = {0x0584: "start_trigger", 0x1663: "sample_clock"}  # *_OutputTerm attributes


@dataclass(eq=False)
class Call:
    """One RPC as the server saw it; fields that do not apply to the RPC stay at their default.

    ``error_code`` is 0 for success, else the DAQmx code returned (-1: UNIMPLEMENTED, -2: a
    FaultPlan's UNAVAILABLE, -3: a read reply over gRPC's message limit). ``data_v`` is what
    a write carried, (channels, n) volts (None once the call is older than the newest
    `LOG_DATA_SAMPLES` written). ``terminal`` is a
    trigger source or an export destination.
    A digital write or read has the lines in ``channel`` and their levels (True: high) in
    ``value``, a tuple with one per line.
    """

    rpc: str
    task: str = ""
    channel: str = ""
    min_v: float | None = None
    max_v: float | None = None
    rate_hz: float | None = None
    samples_per_channel: int | None = None
    sample_mode: str = ""
    regeneration: bool | None = None
    terminal: str = ""
    attribute: int | None = None
    value: Any = None
    data_v: np.ndarray | None = None
    error_code: int = 0


@dataclass
class RunningServer:
    """A started emulator: ``port`` on 127.0.0.1, its ``log``, and the emulated cards."""

    port: int
    system: NiSystem
    unimplemented: list[str] = field(default_factory=list)  # RPCs/attributes asked for, absent
    _ring: deque[Call] = field(default_factory=lambda: deque(maxlen=LOG_CALLS))
    _with_data: deque[Call] = field(default_factory=deque)  # the calls whose data_v is kept
    _data_samples: int = 0
    _counts: Counter[str] = field(default_factory=Counter)
    _server: Any = None

    @property
    def log(self) -> list[Call]:
        """The newest `LOG_CALLS` calls, in arrival order (a copy)."""
        return list(self._ring)

    def call_counts(self) -> dict[str, int]:
        """How many times each RPC was called since the server started (failed calls too;
        not bounded by the log): what a benchmark counts."""
        return dict(self._counts)

    def dac_v(self, channel: str) -> float:
        """The level the emulated DAC ``channel`` ("Dev1/ao0") holds now: the last sample it
        generated (0 V if it never generated), from the emulator's own record."""
        return self.system.dac_v(channel)

    def dac_recent_v(self, channel: str) -> np.ndarray:
        """The newest samples the DAC generated (any task), in order."""
        return self.system.dac_recent_v(channel)

    def dac_finite_v(self, channel: str) -> np.ndarray:
        """The samples finite tasks (the ramps to 0 V) generated on the channel, in order."""
        return self.system.dac_finite_v(channel)

    @property
    def target(self) -> str:
        """``host:port`` for `grpc.insecure_channel` or the driver's ``grpc_target``."""
        return f"127.0.0.1:{self.port}"

    @property
    def sink(self) -> AoSink:
        return self.system.sink

    @property
    def lines(self) -> DioLines:
        return self.system.lines

    def calls(self, rpc: str) -> list[Call]:
        return [c for c in self.log if c.rpc == rpc]

    def _record(self, call: Call) -> None:
        """Log ``call`` (bounded: the newest calls, and the data of the newest writes)."""
        self._ring.append(call)
        self._counts[call.rpc] += 1
        if call.data_v is not None:
            self._with_data.append(call)
            self._data_samples += call.data_v.size
            while self._data_samples > LOG_DATA_SAMPLES and len(self._with_data) > 1:
                old = self._with_data.popleft()
                assert old.data_v is not None
                self._data_samples -= old.data_v.size
                old.data_v = None

    def fire_trigger(self, terminal: str) -> int:
        """An external digital edge on ``terminal`` (e.g. "/Dev1/PFI0"); tasks fired."""
        return self.system.fire_trigger(terminal)

    def underflow(self, task: str) -> None:
        """Make a running non-regenerating AO task underflow (error -200290 on its next call)."""
        self.system.underflow(task)

    def stop(self) -> None:
        """Stop serving at once; clients get UNAVAILABLE from then on. Safe to call twice."""
        if self._server is not None:
            self._server.stop(grace=None).wait()
            self._server = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def serve(
    port: int = 0,
    sink: AoSink | None = None,
    source: AiSource | None = None,
    cards: dict[str, CardSpec] | None = None,
    lines: DioLines | None = None,
    realtime: bool = False,
    faults: FaultPlan = NO_FAULTS,
) -> RunningServer:
    """Start the emulator on 127.0.0.1:``port`` (0: a free port) and return at once.

    ``cards`` default: Dev1 = PCI-6733 (the AO card), Dev2 = PCI-6251 (an AI card). ``sink``
    default: a `RecordingSink`; ``source`` default: 0 V on every AI channel; ``lines``
    (what the digital lines are wired to) default: `RecordingLines`. ``realtime``: the cards
    run on the wall clock, not the virtual one (`ni_timing`). ``faults``: its ``rpc_fault*``
    make one RPC fail (`ValueError` for a name that is no RPC of the service).
    """
    from nidaqmx._stubs import nidaqmx_pb2

    rpcs = nidaqmx_pb2.DESCRIPTOR.services_by_name["NiDAQmx"].methods_by_name
    if faults.rpc_fault is not None and faults.rpc_fault not in rpcs:
        raise ValueError(
            f"faults.rpc_fault = {faults.rpc_fault!r} is not an RPC of NI gRPC Device Server "
            "(names as in nidaqmx_pb2, e.g. 'WriteAnalogF64')"
        )
    system = NiSystem(
        cards or {"Dev1": PCI_6733, "Dev2": PCI_6251},
        sink if sink is not None else RecordingSink(),
        source if source is not None else SilentSource(),
        lines if lines is not None else RecordingLines(),
        WallClock() if realtime else VirtualClock(),
    )
    running = RunningServer(port=0, system=system)
    # no SO_REUSEPORT: a second server on a port in use must fail, not share it unseen
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=8), options=[("grpc.so_reuseport", 0)]
    )
    service = _Service(system, running, nidaqmx_pb2, faults)
    server.add_generic_rpc_handlers([service.handlers()])
    running.port = server.add_insecure_port(f"127.0.0.1:{port}")
    server.start()
    running._server = server
    return running


class _Service:
    """The RPC handlers: protobuf in, `NiSystem` call, protobuf out."""

    def __init__(
        self, system: NiSystem, running: RunningServer, pb: Any, faults: FaultPlan
    ) -> None:
        self.system, self.running, self.pb, self.faults = system, running, pb, faults
        self._log_lock = threading.Lock()
        self._gone = False  # a "gone" fault happened: the link is down for good
        self._arrived: Counter[str] = Counter()  # calls of each RPC so far, counted on arrival

    def handlers(self) -> grpc.GenericRpcHandler:
        methods: dict[str, grpc.RpcMethodHandler] = {}
        for method in self.pb.DESCRIPTOR.services_by_name["NiDAQmx"].methods:
            request_cls = getattr(self.pb, method.input_type.name)
            response_cls = getattr(self.pb, method.output_type.name)
            impl = getattr(self, method.name, None)
            behaviour = self._wrap(method.name, impl, response_cls) if impl else None
            if behaviour is None:
                behaviour = self._unimplemented(method.name)
            factory = (
                grpc.unary_stream_rpc_method_handler
                if method.server_streaming
                else grpc.unary_unary_rpc_method_handler
            )
            methods[method.name] = factory(
                behaviour,
                request_deserializer=request_cls.FromString,
                response_serializer=response_cls.SerializeToString,
            )
        return grpc.method_handlers_generic_handler(SERVICE, methods)

    def _wrap(
        self, rpc: str, impl: Callable[[Any, dict[str, Any]], Any], response_cls: Any
    ) -> Callable[[Any, grpc.ServicerContext], Any]:
        def handle(request: Any, context: grpc.ServicerContext) -> Any:
            note: dict[str, Any] = {}
            if "task" in request.DESCRIPTOR.fields_by_name:
                note["task"] = request.task.name
            if "attribute_raw" in request.DESCRIPTOR.fields_by_name:
                note["attribute"] = _enum(request, "attribute")
            try:
                reply_lost = self._injected_fault(rpc, note)
                try:
                    response = impl(request, note)
                finally:
                    if reply_lost:  # the card acted (or refused); the client hears neither
                        raise _GrpcStatus.unavailable(
                            f"faults.rpc_fault: {rpc} was done, its reply lost on the link"
                        )
            except DaqmxStatus as status:
                self._record(Call(rpc, **note, error_code=status.code))
                metadata = [("ni-error", str(status.code))]
                written = status.samps_per_chan_written
                if written is not None:  # how NI's server sends a partial write's count
                    metadata.append(("ni-samps-per-chan-written", str(written)))
                context.set_trailing_metadata(tuple(metadata))
                context.abort(grpc.StatusCode.UNKNOWN, status.message)
            except _GrpcStatus as failed:
                self._record(Call(rpc, **note, error_code=failed.error_code))
                context.abort(failed.code, str(failed))
            self._record(Call(rpc, **note))
            return response if response is not None else response_cls()

        return handle

    def _injected_fault(self, rpc: str, note: dict[str, Any]) -> bool:
        """The FaultPlan's failure. Before the call acts (so it has no effect at all): a
        link that dropped the request (UNAVAILABLE), a card that could not be reached
        (a DAQmx error: nothing written, started, stopped or cleared), or a link gone for
        good (this call and every later one UNAVAILABLE). True: the call is to act and its
        reply be lost (UNAVAILABLE after the card did it: "reply-lost")."""
        plan = self.faults
        with self._log_lock:
            self._arrived[rpc] += 1
            nth = self._arrived[rpc]
        if not self._gone and (rpc != plan.rpc_fault or nth != plan.rpc_fault_call):
            return False
        if not self._gone and plan.rpc_fault_kind == "reply-lost":
            return True
        if self._gone or plan.rpc_fault_kind == "gone":
            self._gone = True
            raise _GrpcStatus.unavailable(f"faults.rpc_fault: the link is gone ({rpc} call {nth})")
        if plan.rpc_fault_kind == "unavailable":
            raise _GrpcStatus.unavailable(f"faults.rpc_fault: {rpc} call {nth} lost on the link")
        written = 0 if rpc.startswith("Write") else None
        raise DaqmxStatus(plan.rpc_fault_status, note.get("task", ""), written)

    def _unimplemented(self, rpc: str) -> Callable[[Any, grpc.ServicerContext], Any]:
        def handle(request: Any, context: grpc.ServicerContext) -> Any:
            self._record(Call(rpc, error_code=-1), missing=rpc)
            context.abort(grpc.StatusCode.UNIMPLEMENTED, f"{rpc} is not emulated")

        return handle

    def _record(self, call: Call, missing: str = "") -> None:
        with self._log_lock:
            self.running._record(call)
            if missing:
                self.running.unimplemented.append(missing)

    def _no_attribute(self, rpc: str, attribute: int, task: str = "") -> DaqmxStatus:
        with self._log_lock:
            self.running.unimplemented.append(f"{rpc}(0x{attribute:x})")
        return DaqmxStatus(
            st.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
            task,
            property=f"0x{attribute:x}",
            emulator="this property is not emulated",
        )

    def _answer(
        self, rpc: str, note: dict[str, Any], values: dict[int, Any], task: str = ""
    ) -> Any:
        """The ``rpc``'s response holding the value of the attribute asked for, from
        ``values`` (attribute: value); one it does not hold is DAQmx's "not supported"."""
        if note["attribute"] not in values:
            raise self._no_attribute(rpc, note["attribute"], task)
        return getattr(self.pb, f"{rpc}Response")(value=values[note["attribute"]])

    def _channel_counts(
        self, rpc: str, request: Any, note: dict[str, Any], num_chans: int, bytes_per_chan: int
    ) -> Any:
        """A read or write UInt32 attribute: ``num_chans`` (the stream readers and writers
        check it) or ``bytes_per_chan`` of digital lines (one line per channel: Task.read and
        Task.write ask)."""
        task = self.system.task(request.task.name)
        values = {num_chans: len(task.channels), bytes_per_chan: 1}
        return self._answer(rpc, note, values, task.name)

    # ---- system, device, errors -----------------------------------------------------------
    def GetSystemInfoAttributeUInt32(self, request: Any, note: dict[str, Any]) -> Any:
        versions = dict(zip((0x1272, 0x1923, 0x2F22), DRIVER_VERSION, strict=True))
        return self._answer("GetSystemInfoAttributeUInt32", note, versions)

    def GetDeviceAttributeString(self, request: Any, note: dict[str, Any]) -> Any:
        note["channel"] = request.device_name
        card = self.system.card(request.device_name)
        # 0x0631: DAQmx_Dev_ProductType, the only one emulated
        return self._answer("GetDeviceAttributeString", note, {0x0631: card.product_type})

    def GetDeviceAttributeUInt32(self, request: Any, note: dict[str, Any]) -> Any:
        note["channel"] = request.device_name
        card = self.system.card(request.device_name)
        # 0x0632: DAQmx_Dev_SerialNum, the only one emulated
        return self._answer("GetDeviceAttributeUInt32", note, {0x0632: card.serial})

    # ---- task life cycle ------------------------------------------------------------------
    def CreateTask(self, request: Any, note: dict[str, Any]) -> Any:
        name = self.system.create_task(request.session_name)
        note["task"] = name
        return self.pb.CreateTaskResponse(task={"name": name}, new_session_initialized=True)

    def StartTask(self, request: Any, note: dict[str, Any]) -> None:
        self.system.start(request.task.name)

    def StopTask(self, request: Any, note: dict[str, Any]) -> None:
        self.system.stop(request.task.name)

    def ClearTask(self, request: Any, note: dict[str, Any]) -> None:
        self.system.clear(request.task.name)

    def WaitUntilTaskDone(self, request: Any, note: dict[str, Any]) -> None:
        self.system.wait_until_done(request.task.name, request.time_to_wait)

    def GetTaskAttributeString(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        values = {0x1276: task.name, 0x1273: ", ".join(task.physical)}  # Task_Name, _Channels
        return self._answer("GetTaskAttributeString", note, values, task.name)

    # ---- channels -------------------------------------------------------------------------
    def CreateAOVoltageChan(self, request: Any, note: dict[str, Any]) -> None:
        self._create_channel("ao", request, note)

    def CreateAIVoltageChan(self, request: Any, note: dict[str, Any]) -> None:
        self._create_channel("ai", request, note)

    def _create_channel(self, kind: str, request: Any, note: dict[str, Any]) -> None:
        note.update(channel=request.physical_channel, min_v=request.min_val, max_v=request.max_val)
        if _enum(request, "units") != _VOLTS or request.custom_scale_name:
            raise DaqmxStatus(
                st.INVALID_ATTRIBUTE_VALUE,
                request.task.name,
                property=f"DAQmx_{kind.upper()}_Voltage_Units",
                emulator="only volts are emulated",
            )
        self.system.add_channels(
            request.task.name, kind, request.physical_channel, request.min_val, request.max_val
        )

    def CreateDOChan(self, request: Any, note: dict[str, Any]) -> None:
        self._create_lines("do", request, note)

    def CreateDIChan(self, request: Any, note: dict[str, Any]) -> None:
        self._create_lines("di", request, note)

    def _create_lines(self, kind: str, request: Any, note: dict[str, Any]) -> None:
        note["channel"] = request.lines
        per_line = _enum(request, "line_grouping") == _CHAN_PER_LINE
        self.system.add_lines(request.task.name, kind, request.lines, per_line)

    def GetChanAttributeInt32(self, request: Any, note: dict[str, Any]) -> Any:
        note["channel"] = request.channel
        chans = self.system.channels(request.task.name, request.channel)
        if not chans:
            raise DaqmxStatus(st.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK, request.task.name)
        values = {
            0x187F: _CHAN_TYPE[chans[0].kind],  # DAQmx_ChanType
            0x0695: _USAGE_VOLTAGE,  # DAQmx_AI_MeasType (Task.read asks)
        }
        if note["attribute"] not in values:
            raise self._no_attribute("GetChanAttributeInt32", note["attribute"], request.task.name)
        return self.pb.GetChanAttributeInt32Response(value_raw=values[note["attribute"]])

    def SetChanAttributeBool(self, request: Any, note: dict[str, Any]) -> None:
        note.update(channel=request.channel, value=request.value)
        if note["attribute"] != 0x183A:  # DAQmx_AO_UseOnlyOnBrdMem
            raise self._no_attribute("SetChanAttributeBool", note["attribute"], request.task.name)
        self.system.set_onboard_only(request.task.name, request.channel, request.value)

    # ---- timing, buffer, regeneration, triggers ------------------------------------------
    def CfgSampClkTiming(self, request: Any, note: dict[str, Any]) -> None:
        mode = _SAMPLE_MODES.get(_enum(request, "sample_mode"), "hw-timed single point")
        note.update(
            rate_hz=request.rate,
            sample_mode=mode,
            samples_per_channel=request.samps_per_chan,
            terminal=request.source,
        )
        self.system.cfg_timing(
            request.task.name, request.rate, mode, request.samps_per_chan, request.source
        )

    def GetTimingAttributeDouble(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        if note["attribute"] != 0x1344:  # DAQmx_SampClk_Rate
            raise self._no_attribute("GetTimingAttributeDouble", note["attribute"], task.name)
        return self.pb.GetTimingAttributeDoubleResponse(value=task.rate_hz)

    def SetWriteAttributeInt32(self, request: Any, note: dict[str, Any]) -> None:
        value = _enum(request, "value")
        if note["attribute"] != 0x1453 or value not in (
            _ALLOW_REGENERATION,
            _DONT_ALLOW_REGENERATION,
        ):
            raise self._no_attribute("SetWriteAttributeInt32", note["attribute"], request.task.name)
        note.update(regeneration=value == _ALLOW_REGENERATION, value=value)
        self.system.set_regeneration(request.task.name, value == _ALLOW_REGENERATION)

    def GetWriteAttributeUInt32(self, request: Any, note: dict[str, Any]) -> Any:
        # Write_NumChans, Write_DigitalLines_BytesPerChan
        return self._channel_counts("GetWriteAttributeUInt32", request, note, 0x217E, 0x217F)

    def GetWriteAttributeUInt64(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        if note["attribute"] != 0x192B:  # DAQmx_Write_TotalSampPerChanGenerated
            raise self._no_attribute("GetWriteAttributeUInt64", note["attribute"], task.name)
        return self.pb.GetWriteAttributeUInt64Response(value=self.system.generated(task))

    def SetBufferAttributeUInt32(self, request: Any, note: dict[str, Any]) -> None:
        note.update(samples_per_channel=request.value, value=request.value)
        if note["attribute"] != 0x186D:  # DAQmx_Buf_Output_BufSize
            raise self._no_attribute(
                "SetBufferAttributeUInt32", note["attribute"], request.task.name
            )
        self.system.set_buffer_samples(request.task.name, request.value)

    def CfgDigEdgeStartTrig(self, request: Any, note: dict[str, Any]) -> None:
        note["terminal"] = request.trigger_source
        self.system.set_start_trigger(request.task.name, request.trigger_source)

    def SetExportedSignalAttributeString(self, request: Any, note: dict[str, Any]) -> None:
        note["terminal"] = request.value
        signal = _EXPORTED.get(note["attribute"])
        if signal is None:
            raise self._no_attribute(
                "SetExportedSignalAttributeString", note["attribute"], request.task.name
            )
        self.system.export_signal(request.task.name, signal, request.value)

    # ---- data -----------------------------------------------------------------------------
    def WriteAnalogF64(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        note["samples_per_channel"] = request.num_samps_per_chan
        block = _written_block(request, task, np.asarray(request.write_array, dtype=np.float64))
        note["data_v"] = block
        written = self.system.write(task.name, block, request.auto_start, request.timeout)
        return self.pb.WriteAnalogF64Response(samps_per_chan_written=written)

    def GetReadAttributeString(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        if note["attribute"] != 0x1823:  # DAQmx_Read_ChannelsToRead
            raise self._no_attribute("GetReadAttributeString", note["attribute"], task.name)
        return self.pb.GetReadAttributeStringResponse(value=", ".join(task.physical))

    def GetReadAttributeUInt32(self, request: Any, note: dict[str, Any]) -> Any:
        # Read_NumChans, Read_DigitalLines_BytesPerChan
        return self._channel_counts("GetReadAttributeUInt32", request, note, 0x217B, 0x217C)

    def ReadAnalogF64(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        reply_bytes = 8 * max(request.num_samps_per_chan, 0) * len(task.channels)
        if reply_bytes > MAX_MESSAGE_BYTES:
            # The client could not take the reply (RESOURCE_EXHAUSTED, as from NI's server);
            # refused before reading, so the emulator never builds it.
            raise _GrpcStatus(
                grpc.StatusCode.RESOURCE_EXHAUSTED,
                REPLY_TOO_LARGE,
                f"Received message larger than max ({reply_bytes} vs. {MAX_MESSAGE_BYTES})",
            )
        block = self.system.read(task.name, request.num_samps_per_chan, request.timeout)
        note["samples_per_channel"] = int(block.shape[1])
        layout_by_channel = _enum(request, "fill_mode") == _GROUP_BY_CHANNEL
        flat = block.ravel() if layout_by_channel else block.T.ravel()
        return self.pb.ReadAnalogF64Response(
            read_array=flat.tolist(), samps_per_chan_read=int(block.shape[1])
        )

    def WriteDigitalLines(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        n = request.num_samps_per_chan
        note.update(channel=", ".join(task.physical), samples_per_channel=n)
        flat = np.frombuffer(request.write_array, dtype=np.uint8) != 0  # one byte per line
        high = _written_block(request, task, flat)
        note["value"] = tuple(bool(v) for v in high[:, -1]) if n else ()
        self.system.write_lines(task.name, high)
        return self.pb.WriteDigitalLinesResponse(samps_per_chan_written=n)

    def ReadDigitalLines(self, request: Any, note: dict[str, Any]) -> Any:
        task = self.system.task(request.task.name)
        note["channel"] = ", ".join(task.physical)
        high = self.system.read_lines(task.name, request.num_samps_per_chan)
        note.update(samples_per_channel=1, value=tuple(bool(v) for v in high[:, 0]))
        return self.pb.ReadDigitalLinesResponse(
            read_array=high.astype(np.uint8).tobytes(), samps_per_chan_read=1, num_bytes_per_samp=1
        )


class _GrpcStatus(Exception):
    """A gRPC failure that is no DAQmx error: ``code``, and the `Call.error_code` to log."""

    def __init__(self, code: grpc.StatusCode, error_code: int, details: str) -> None:
        super().__init__(details)
        self.code, self.error_code = code, error_code

    @classmethod
    def unavailable(cls, details: str) -> _GrpcStatus:
        """A FaultPlan's UNAVAILABLE: the call never reached the card."""
        return cls(grpc.StatusCode.UNAVAILABLE, INJECTED_UNAVAILABLE, details)


def _written_block(request: Any, task: Task, flat: np.ndarray) -> np.ndarray:
    """A Write* request's ``flat`` samples as (channels, n), or DAQmx's status for a count
    that does not fill every channel."""
    n, channels = request.num_samps_per_chan, max(len(task.channels), 1)
    if n < 0 or flat.size != n * channels:
        raise DaqmxStatus(
            st.INCONSISTENT_NUM_SAMPLES_TO_WRITE,
            task.name,
            number_of_samples_per_channel=n,
            data_array_size=flat.size,
        )
    if _enum(request, "data_layout") == _GROUP_BY_CHANNEL:
        return flat.reshape(channels, n)
    return flat.reshape(n, channels).T


def _enum(request: Any, name: str) -> int:
    """An enum field sent either as the enum (``name``) or raw (``name_raw``)."""
    which = request.WhichOneof(f"{name}_enum") or f"{name}_raw"
    return int(getattr(request, which))
