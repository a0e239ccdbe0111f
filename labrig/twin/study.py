"""Design studies on Dask: batches of points to workers, rows streamed to the study file.

The client (this process) owns the file: it hands each worker task a batch of point indices
with their values, writes the rows as batches come back (in any order), and keeps a bounded
number of batches in flight, so the batches' memory stays flat however many points the
design has (what grows with it, the done flags and a Latin hypercube's permutations, is why a
design has at most `design.MAX_POINTS`). A restarted study skips every row the file has
done (`study_file`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from labrig.twin.points import Setting, evaluate
from labrig.twin.study_spec import Study

IN_FLIGHT_PER_WORKER = 3  # enough to keep a worker busy while the client writes


@dataclass(frozen=True)
class StudyProgress:
    done: int  # rows done in the file, those of earlier runs included
    total: int
    computed: int  # rows computed by this run
    elapsed_s: float


def run_batch(
    setting: Setting, names: tuple[str, ...], rows: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, dict[str, Any]]:
    """The worker's task: one batch of points."""
    return rows, evaluate(setting, names, values)


def warm_up(setting: Setting) -> None:
    evaluate(setting, (), np.empty((1, 0)))


def pending_batches(study: Study, done: np.ndarray) -> Iterator[np.ndarray]:
    """The rows not done, in batches of at most ``study.batch`` (in design order)."""
    size = study.design.size
    for start in range(0, size, study.batch):
        stop = min(start + study.batch, size)
        rows = np.flatnonzero(~done[start:stop]) + start
        if rows.size:
            yield rows


def run_study(
    study: Study,
    out: Path,
    client: Any,
    on_progress: Callable[[StudyProgress], None] = lambda p: None,
) -> StudyProgress:
    """Compute every point of ``study`` not yet done in ``out`` (laid out if new) on the
    Dask ``client``'s workers; the final progress."""
    from distributed import as_completed

    from labrig.twin import study_file

    if not out.exists():
        study_file.lay_out(out, study)
    writer = study_file.StudyWriter(out, study)
    try:
        total, computed = study.design.size, 0
        already = int(writer.done.sum())
        on_progress(StudyProgress(already, total, 0, 0.0))
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        # every worker imports the model and compiles its kernel before the clock starts:
        # the rate (and the ETA) is then the study's, not the workers' start-up
        client.run(warm_up, study.setting)
        started = time.monotonic()
        batches = pending_batches(study, writer.done.copy())
        names = study.design.names

        def submit(rows: np.ndarray) -> Any:
            return client.submit(
                run_batch, study.setting, names, rows, study.design.values(rows), pure=False
            )

        running = as_completed([submit(b) for b in _take(batches, workers * IN_FLIGHT_PER_WORKER)])
        for future in running:
            rows, columns = future.result()
            future.release()
            for more in _take(batches, 1):
                running.add(submit(more))
            columns |= dict(zip(names, study.design.values(rows).T, strict=True))
            writer.write(rows, columns)
            computed += rows.size
            on_progress(
                StudyProgress(already + computed, total, computed, time.monotonic() - started)
            )
        return StudyProgress(already + computed, total, computed, time.monotonic() - started)
    finally:
        writer.close()


def _take(batches: Iterator[np.ndarray], count: int) -> list[np.ndarray]:
    return [b for _, b in zip(range(count), batches, strict=False)]


@contextlib.contextmanager
def cluster_client(
    scheduler: str | None, workers: int | None, processes: bool = True
) -> Iterator[Any]:
    """A Dask client: of the cluster at ``scheduler``, or of a `LocalCluster` of ``workers``
    (default: this machine's cores) started here and closed on every way out (Ctrl-C and
    errors too)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler, timeout="30s") as client:
            yield client
        return
    count = workers or os.cpu_count() or 1
    with (
        LocalCluster(
            n_workers=count,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=":0",  # a free port: never another cluster's 8787
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client
