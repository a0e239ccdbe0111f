"""Protocol emulators: the simulated bench behind the real wire protocols.

Each emulator is its own module and imports nothing of the others, so using one does not pay
for another's dependencies. The NI gRPC Device Server subset: `ni_grpc.serve` (see
docs/ni-grpc-emulator.md), its DAQmx model in `ni_model`, the sink and source interfaces
in `ni_sink`, DAQmx status codes in `ni_status`.
"""
