"""A writer for the crash tests: ``python -m tests.labrig.recording.writer_process MODE FILE``.

``stream FILE``: record runs of 1 s acquisition (0.1 s blocks) one after another, as fast as it
can, until killed; print "ready", "start RUN", "flushed RUN DRIVE SENSOR" after every flush
and "finish RUN", each line once its data is in the file.
``append FILE``: the same, but each run in a session of its own, appended to the file.
``hang-in-layout FILE``: record one run, then stop for good in the middle of laying out the
second (the only moments the file is open without SWMR) and print "in layout".
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import labrig.recording.writer as writer
from labrig.recording import Recorder
from tests.labrig.recording import example

BLOCKS_PER_RUN = 10


def record_run(recorder: Recorder) -> None:
    run = recorder.start_run(example.setup())
    print("start", run.name, flush=True)
    drive_n = int(example.DRIVE_RATE_HZ * example.BLOCK_S)
    sensor_n = int(example.SENSOR_RATE_HZ * example.BLOCK_S)
    flushed = run.flushed
    for k in range(BLOCKS_PER_RUN):
        run.write_drive(example.drive_v(k * drive_n, (k + 1) * drive_n))
        run.write_sensor("rotor", example.sensor_block(k * sensor_n, sensor_n))
        if run.flushed != flushed:
            flushed = run.flushed
            print("flushed", run.name, flushed["drive"], flushed["rotor"], flush=True)
    run.finish("complete", example.steps())
    print("finish", run.name, flush=True)


def main(mode: str, path: Path) -> None:
    recorder = Recorder(path, operator="test")
    print("ready", flush=True)
    if mode == "stream":
        while True:
            record_run(recorder)
    if mode == "append":
        while True:
            record_run(recorder)
            recorder.close()
            recorder = Recorder(path, append=True, operator="test")
    record_run(recorder)
    original = writer.new_run

    def hang(*args: Any, **kwargs: Any) -> Any:
        original(*args, **kwargs)
        print("in layout", flush=True)
        time.sleep(60)
        raise SystemExit(1)

    writer.new_run = hang
    recorder.start_run(example.setup())


if __name__ == "__main__":
    main(sys.argv[1], Path(sys.argv[2]))
