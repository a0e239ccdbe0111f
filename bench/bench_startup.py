"""Cold start of `labrig --help` (the target is < 0.5 s): median of several fresh processes."""

from __future__ import annotations

import platform
import shutil
import statistics
import subprocess
import sys
import time

RUNS = 9


def main() -> None:
    labrig = shutil.which("labrig") or sys.exit("labrig is not installed in this environment")
    seconds = []
    for _ in range(RUNS):
        start = time.perf_counter()
        subprocess.run([labrig, "--help"], check=True, stdout=subprocess.DEVNULL)
        seconds.append(time.perf_counter() - start)
    print(f"machine: {platform.node()} {platform.machine()} python {platform.python_version()}")
    print(
        f"labrig --help: median {statistics.median(seconds) * 1e3:.0f} ms "
        f"(min {min(seconds) * 1e3:.0f}, max {max(seconds) * 1e3:.0f}) over {RUNS} runs"
    )


if __name__ == "__main__":
    main()
