"""Faults the simulated bench can be told to suffer, on its own virtual clock.

Each fault starts at a bench time in seconds (None: never). Times are the bench's, counted
from when it was built, so they are reproducible whatever the wall clock does; a sequence's
runs follow one another on that clock. What each fault leads to is in docs/safety.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OVER_RANGE = 1.05  # an out-of-range reading: 5 % past the far end of the range


@dataclass(frozen=True)
class FaultPlan:
    # labrig.config.schema.FaultsConfig's twin (same fields and defaults, a test checks):
    # sim_backend may not import labrig; that one adds the config's validation and docs.
    sensor_dropout_at_s: float | None = None  # samples lost (flagged missing) ...
    sensor_dropout_s: float = 0.01  # ... for this long
    sensor_out_of_range_at_s: float | None = None  # the target read past the range ...
    sensor_out_of_range_s: float = 0.01  # ... for this long
    sensor_stall_at_s: float | None = None  # no sample comes after this
    daq_underflow_at_s: float | None = None  # the AO queue is lost: the task runs dry
    amplifier_overcurrent_at_s: float | None = None  # the amplifier shuts down
    # Faults of the wire, done by `labrig emulate`'s emulators at these bench times; the
    # bench itself ignores them.
    sensor_garbled_at_s: float | None = None  # one capaNCDT frame (packet, reply) garbled
    sensor_truncated_at_s: float | None = None  # one capaNCDT frame cut short
    grpc_loss_at_s: float | None = None  # the NI gRPC Device Server goes away
    # One RPC of the NI gRPC emulator fails at its n-th call since the emulator started
    # (sim_backend/emulators/ni_grpc.py; docs/ni-grpc-emulator.md says what each does).
    rpc_fault: str | None = None  # the RPC, as named in nidaqmx_pb2 ("WriteAnalogF64")
    rpc_fault_call: int = 1  # its n-th call fails
    # "unavailable" once | "daqmx" status once | "gone" | "reply-lost": done, then UNAVAILABLE
    rpc_fault_kind: str = "unavailable"
    rpc_fault_status: int = -201003  # the DAQmx code of kind "daqmx": device cannot be accessed

    def sensor_window(self, t_s: np.ndarray, at_s: float | None, length_s: float) -> np.ndarray:
        """True for the sample times ``t_s`` inside a fault window."""
        if at_s is None:
            return np.zeros(t_s.shape, dtype=bool)
        return (t_s >= at_s) & (t_s < at_s + length_s)

    def stalled_from(self, t_s: np.ndarray) -> int:
        """How many of the sample times ``t_s`` are delivered before a stall."""
        if self.sensor_stall_at_s is None:
            return t_s.size
        return int(np.searchsorted(t_s, self.sensor_stall_at_s))


NO_FAULTS = FaultPlan()
