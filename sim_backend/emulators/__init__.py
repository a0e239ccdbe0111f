"""Protocol emulators: the simulated bench behind the real wire protocols.

`serve` starts an NI gRPC Device Server subset that the unmodified nidaqmx client talks to;
see docs/ni-grpc-emulator.md.
"""

from sim_backend.emulators.ni_grpc import Call, RunningServer, serve
from sim_backend.emulators.ni_model import PCI_6251, PCI_6733, CardSpec
from sim_backend.emulators.ni_sink import AiSource, AoBlock, AoSink, RecordingSink, SilentSource
from sim_backend.emulators.ni_status import DaqmxStatus

__all__ = [
    "PCI_6251",
    "PCI_6733",
    "AiSource",
    "AoBlock",
    "AoSink",
    "Call",
    "CardSpec",
    "DaqmxStatus",
    "RecordingSink",
    "RunningServer",
    "SilentSource",
    "serve",
]
