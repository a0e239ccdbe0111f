"""Recording runs to HDF5 and reading them back; the format is docs/hdf5-format.md.

Writer (the run engine): `Recorder` → `Recorder.start_run(RunSetup)` → `RunWriter`.
Reader (CLI, GUI, analysis): `open(path)` → `Recording` → `Run`.
This package imports h5py: import it inside the function that needs it, not at CLI start-up.
"""

from labrig.recording.layout import FORMAT_VERSION
from labrig.recording.opening import FileState
from labrig.recording.provenance import Provenance
from labrig.recording.reader import BlockTable, Drive, Recording, Run, Session, Stream, open
from labrig.recording.spec import DriveSetup, RunSetup, Simulation, StreamSetup
from labrig.recording.writer import Recorder, RunWriter

__all__ = [
    "FORMAT_VERSION",
    "BlockTable",
    "Drive",
    "DriveSetup",
    "FileState",
    "Provenance",
    "Recorder",
    "Recording",
    "Run",
    "RunSetup",
    "RunWriter",
    "Session",
    "Simulation",
    "Stream",
    "StreamSetup",
    "open",
]
