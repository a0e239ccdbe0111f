"""A reader process for the SWMR test: ``python -m tests.labrig.recording.swmr_reader_process``.

Opens FILE while it is being recorded and prints the rotor samples of run 1 each time the
number grows, until it reaches TARGET (the test's timeout guards against a hang).
"""

from __future__ import annotations

import sys
import time

import labrig.recording


def main(path: str, target: int) -> None:
    with labrig.recording.open(path) as rec:
        print("state", rec.state.value, flush=True)
        stream = rec.run(1).streams["rotor"]
        seen = -1
        while seen < target:
            samples = stream.samples
            if samples != seen:
                values = stream.displacement_m  # the data, not only the shape, are there
                assert values.shape == (samples,)
                print("samples", samples, flush=True)
                seen = samples
            time.sleep(0.001)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
