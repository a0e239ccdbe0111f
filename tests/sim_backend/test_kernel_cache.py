"""The compiled loops load from numba's disk cache without numba's registry refresh
(`kernels._CacheLoadedAsCompiled`), and the code so loaded gives the numbers the compiled
code gives; numba still compiles in that process afterwards (its compiler refreshes them).
No time is measured: bench/bench_simulate.py has the command's start-up."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# a fresh process: a simulated run's steps and a block through the simulated bench's chain,
# and whether numba's implementations were imported (the refresh imports them all)
CHILD = """
import json, sys
import numpy as np
from labrig.config import load_rig
from labrig.rig import sim_bench
from labrig.simulation import cycle_steps
from labrig.waveforms import PowerDrive
from sim_backend.physics import FrictionParams
steps = cycle_steps(FrictionParams(load_kg=1e-3), PowerDrive(100.0, 500.0, 8, 1e-3, 20e-6), 1e6, 3)
bench = sim_bench(load_rig(None))
sheet = bench._chain(np.linspace(0.0, 5.0, 3000))
refreshed = "numba.np.arraymath" in sys.modules
import numba
from sim_backend import kernels
x, cached, compiled = np.linspace(0.0, 1.0, 50), np.empty(50), np.empty(50)
kernels.one_pole(x, 0.3, 0.0, cached)
numba.njit(kernels.one_pole.py_func)(x, 0.3, 0.0, compiled)  # no cache: compiled here
same = bool((cached == compiled).all())
print(json.dumps([steps.tolist(), sheet[::500].tolist(), refreshed, same]))
"""


def child() -> list:
    done = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_cached_loops_load_without_the_registries_and_give_the_same_numbers() -> None:
    first = child()  # compiles what the cache lacks (a fresh clone), or loads it
    steps, sheet, refreshed, compiled_later_is_the_same = child()  # all from the cache
    assert refreshed is False, "numba's registries were refreshed to load the cache"
    assert [steps, sheet] == first[:2]
    assert len(steps) == 3 and 100e-6 < steps[-1] < 200e-6 and len(sheet) == 6
    assert compiled_later_is_the_same is True
