"""`labrig study`: designs, the study file, resume after SIGKILL, the CLI.

Every cluster here is a small in-process one (threads); nothing is asserted about speed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from drivers.errors import ConfigError
from labrig.cli.main import main
from labrig.reproduce import power, steady_step_rad
from labrig.twin.design import RANDOM_BLOCK, Axis, Design
from labrig.twin.points import STATUS_OK, STATUS_PHYSICS, evaluate
from labrig.twin.study import cluster_client, run_study
from labrig.twin.study_file import StudyWriter, read_results
from labrig.twin.study_spec import load_study
from sim_backend.physics import FrictionParams

GRID = """
[study]
design = "grid"
cycles = 3
batch = 2
[fixed]
waveform = "power"
amplitude_v = 100.0
frequency_hz = 500.0
rise_s = 1e-3
return_s = 20e-6
[axes]
load_kg = { values = [0.0, 1e-3, 3e-3] }
n = { values = [4.0, 10.0, 16.0] }
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_a_grid_runs_its_first_axis_outermost() -> None:
    d = Design("grid", (Axis("a", 0, 1, values=(0.0, 1.0)), Axis("b", 0, 2, num=3)), 6)
    assert d.values(np.arange(6)).tolist() == [
        [0, 0], [0, 1], [0, 2], [1, 0], [1, 1], [1, 2]
    ]  # fmt: skip


@pytest.mark.parametrize("method", ["random", "lhs"])
def test_a_point_is_the_same_however_the_points_are_batched(method: str) -> None:
    size = RANDOM_BLOCK + 100
    d = Design(method, (Axis("n", 1, 32), Axis("preload_n", 0.01, 0.1, log=True)), size, seed=7)
    whole = d.values(np.arange(size))
    for rows in (np.array([0, RANDOM_BLOCK + 3, 5]), np.arange(RANDOM_BLOCK - 2, RANDOM_BLOCK + 2)):
        assert np.array_equal(d.values(rows), whole[rows])
    assert (whole[:, 0] >= 1).all() and (whole[:, 0] < 32).all()
    assert (whole[:, 1] >= 0.01).all() and (whole[:, 1] < 0.1).all()
    other = Design(method, d.axes, size, seed=8).values(np.arange(size))
    assert not np.array_equal(other, whole)


def test_a_latin_hypercube_puts_one_point_in_every_stratum_of_every_axis() -> None:
    size = 500
    d = Design("lhs", (Axis("n", 0, 1), Axis("load_kg", 0, 1), Axis("rise_s", 0, 1)), size, 3)
    strata = np.floor(d.values(np.arange(size)) * size).astype(int)
    for k in range(3):
        assert sorted(strata[:, k]) == list(range(size))


def test_points_are_the_papers_steady_steps_and_refused_physics_is_said() -> None:
    """The step of a point is labrig reproduce's (Fig. 10): the mean of the cycles after the
    first; a 3 g load that 0.06 N cannot hold is status 'physics refused', not a number."""
    study = load_study(write(Path(os.environ.get("TMPDIR", "/tmp")), GRID, "h8_grid.toml"))
    out = evaluate(study.setting, study.design.names, study.design.values(np.arange(9)))
    for i, (load_kg, n) in enumerate(study.design.values(np.arange(9))):
        if load_kg > 2e-3:
            assert out["status"][i] == STATUS_PHYSICS and np.isnan(out["mean_step_rad"][i])
            continue
        expected = steady_step_rad(FrictionParams(load_kg=load_kg), power(n))
        assert out["status"][i] == STATUS_OK
        assert out["mean_step_rad"][i] == pytest.approx(expected, rel=1e-12)
        assert out["mean_velocity_rad_s"][i] == pytest.approx(expected * 500.0)


def test_a_study_writes_one_row_per_point_with_units_and_nexus_attributes(tmp_path: Path) -> None:
    study = load_study(write(tmp_path, GRID))
    out = tmp_path / "s.h5"
    seen: list[int] = []
    with cluster_client(None, 2, processes=False) as client:
        final = run_study(study, out, client, lambda p: seen.append(p.done))
    assert (final.done, final.total, final.computed) == (9, 9, 9)
    assert seen[0] == 0 and seen[-1] == 9 and seen == sorted(seen)
    expected = evaluate(study.setting, study.design.names, study.design.values(np.arange(9)))
    with read_results(out) as data:
        assert data.attrs["NX_class"] == "NXdata" and data.attrs["signal"] == "mean_step_rad"
        assert list(data.attrs["axes"]) == ["load_kg"] and data.attrs["n_indices"] == 0
        assert data["mean_step_rad"].attrs["units"] == "rad"
        assert data["load_kg"].attrs["units"] == "kg"
        assert data["done"][()].tolist() == [1] * 9
        assert np.array_equal(data["mean_step_rad"][()], expected["mean_step_rad"], equal_nan=True)
        assert data["n"][()].tolist() == [4, 10, 16] * 3
    with cluster_client(None, 1, processes=False) as client:  # done: nothing computed again
        assert run_study(study, out, client).computed == 0


KILLER = """
import os, signal, sys
from pathlib import Path
from labrig.twin import study_file
from labrig.twin.study import cluster_client, run_study
from labrig.twin.study_spec import load_study

WHERE, AT = sys.argv[3], int(sys.argv[4])

def die():
    os.kill(os.getpid(), signal.SIGKILL)

class DieAfter:
    # an h5py dataset or file that does what it is asked, then SIGKILLs the process
    def __init__(self, target):
        self._target = target
    def __getattr__(self, name):
        return getattr(self._target, name)
    def __setitem__(self, key, value):
        self._target[key] = value
        die()
    def flush(self):
        self._target.flush()
        die()

class KilledWriter(study_file.StudyWriter):
    # killed inside its AT-th write: after its first column's rows ("mid-rows"), after the
    # rows' flush ("rows-flushed"), after the done flags' write, before their flush
    # ("flags-written")
    writes = 0
    def write(self, rows, columns):
        KilledWriter.writes += 1
        if KilledWriter.writes == AT and WHERE != "progress":
            print(rows.tolist(), flush=True)
            if WHERE == "mid-rows":
                first = next(iter(columns))
                self._columns[first] = DieAfter(self._columns[first])
            elif WHERE == "rows-flushed":
                self._file = DieAfter(self._file)
            else:
                self._columns[study_file.DONE] = DieAfter(self._columns[study_file.DONE])
        super().write(rows, columns)

def kill_after(p):  # "progress": rows and flags written and flushed
    if WHERE == "progress" and p.done >= AT * 2:
        die()

study_file.StudyWriter = KilledWriter
with cluster_client(None, 1, processes=False) as client:
    run_study(load_study(Path(sys.argv[1])), Path(sys.argv[2]), client, kill_after)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
@pytest.mark.parametrize("where", ["progress", "mid-rows", "rows-flushed", "flags-written"])
def test_a_study_killed_with_sigkill_opens_and_resumes_losing_no_finished_point(
    tmp_path: Path, where: str
) -> None:
    """The writer is killed (SIGKILL, in the process: no cleanup of any kind) in its 4th batch
    of 2 points of 24: once it is written and flushed (progress), or inside the write: after
    the batch's first column, after the rows' flush, after the done flags' write but before
    their flush. The file opens; every done row is the uninterrupted study's; a batch killed
    before its flags were written is not done; a restart computes exactly the rows not done:
    the result is the uninterrupted study's, row for row."""
    text = GRID.replace("[0.0, 1e-3, 3e-3]", "[0.0, 0.5e-3, 1e-3, 1.5e-3]").replace(
        "[4.0, 10.0, 16.0]", "[2.0, 6.0, 10.0, 14.0, 18.0, 24.0]"
    )
    path, out = write(tmp_path, text), tmp_path / "killed.h5"
    command = [sys.executable, "-c", KILLER, str(path), str(out), where, "4"]
    killed = subprocess.run(command, check=False, capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    study = load_study(path)
    expected = evaluate(study.setting, study.design.names, study.design.values(np.arange(24)))
    with read_results(out) as data:
        done = data["done"][()].astype(bool)
        steps = data["mean_step_rad"][()]
    assert 6 <= int(done.sum()) < 24
    assert np.array_equal(steps[done], expected["mean_step_rad"][done])
    if where in ("mid-rows", "rows-flushed"):
        batch = [int(x) for x in killed.stdout.strip("[]\n").split(",")]
        assert len(batch) == 2 and not done[batch].any()
    with cluster_client(None, 2, processes=False) as client:
        final = run_study(study, out, client)
    assert (final.computed, final.done) == (24 - int(done.sum()), 24)
    with read_results(out) as data:
        assert np.array_equal(data["mean_step_rad"][()], expected["mean_step_rad"])
        assert data["done"][()].all()


def test_a_file_of_another_study_or_being_written_is_refused(tmp_path: Path) -> None:
    study = load_study(write(tmp_path, GRID))
    out = tmp_path / "s.h5"
    with cluster_client(None, 1, processes=False) as client:
        run_study(study, out, client)
    other = load_study(write(tmp_path, GRID.replace("cycles = 3", "cycles = 4"), "o.toml"))
    with pytest.raises(Exception, match="recorded from another study"):
        StudyWriter(out, other)
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w", libver="v110") as f:
        f["x"] = 1
    before = plain.read_bytes()
    with pytest.raises(Exception, match="not a labrig study file"):
        StudyWriter(plain, study)
    assert plain.read_bytes() == before  # not written to, flags and all
    writer = StudyWriter(out, study)
    try:
        with pytest.raises(Exception, match="another labrig study is writing"):
            StudyWriter(out, study)
    finally:
        writer.close()


def test_without_a_file_lock_a_file_marked_open_for_writing_is_refused_not_cleared(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Windows has no flock (simulated: fcntl cannot be imported), so nothing proves that the
    writer which marked the file open for writing is gone: a second writer is refused with
    how to clear the flags, and the live writer's file is not touched. A closed file opens."""
    study = load_study(write(tmp_path, GRID))
    out = tmp_path / "s.h5"
    with cluster_client(None, 1, processes=False) as client:
        run_study(study, out, client)
    monkeypatch.setitem(sys.modules, "fcntl", None)  # `import fcntl` raises ImportError
    writer = StudyWriter(out, study)  # closed: no flags to clear
    try:
        before = out.read_bytes()
        with pytest.raises(ConfigError, match=r"open for writing.*h5clear -s") as refused:
            StudyWriter(out, study)
        assert "\n" not in str(refused.value)
        assert out.read_bytes() == before  # the live writer's flags are still set
    finally:
        writer.close()
    with read_results(out) as data:
        assert data["done"][()].tolist() == [1] * 9


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[study]\ndesign = 'sobol'\n[axes]\nn = { low = 1, high = 2 }", "allowed: grid, random"),
        ("[study]\ndesign = 'lhs'\npoints = 10\n[axes]\nnn = { low = 1, high = 2 }", "'n'"),
        ("[study]\ndesign = 'random'\npoints = 10\n[axes]\nn = { low = 3, high = 2 }", "below"),
        ("[study]\n[axes]\nn = { start = 1, stop = 2, num = 2 }\n[fixed]\nn = 3.0", "both"),
        ("[study]\ndesign = 'lhs'\n[axes]\nn = { low = 1, high = 2 }", "study.points"),
        ("[study]\nrate_hz = 0\n[axes]\nn = { values = [2.0] }", "study.rate_hz = 0"),
        ("[study]\nrate_hz = 1e12\n[axes]\nn = { values = [2.0] }", "at most 1e+07 Hz"),
        # 10^7 points at most: the file is laid out whole, an LHS holds a permutation per axis
        (
            "[study]\ndesign = 'lhs'\npoints = 10_000_001\n[axes]\nn = { low = 1, high = 2 }",
            "1..10,000,000",
        ),
        (
            "[study]\n[axes]\nn = { start = 1, stop = 2, num = 4000 }\n"
            "load_kg = { start = 0, stop = 1e-3, num = 4000 }",
            "16,000,000 points",
        ),
    ],
)
def test_a_bad_study_file_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    assert main(["study", str(write(tmp_path, text)), "--threads"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_study_whose_every_point_is_refused_says_so_and_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No frequency of the axis is a whole number of samples a period at 1 MS/s: every row is
    "drive refused"; the file is kept (each row done, NaN), the command fails in one line with
    the first point and its reason, not a success exit over a file of NaNs."""
    text = GRID.replace("frequency_hz = 500.0\n", "").replace(
        "n = { values = [4.0, 10.0, 16.0] }", "frequency_hz = { values = [333.0, 777.0] }"
    )
    path, out = write(tmp_path, text), tmp_path / "r.h5"
    assert main(["study", str(path), "--out", str(out), "--threads", "--workers", "1"]) == 1
    captured = capsys.readouterr()
    assert "6/6 points done" in captured.out
    err = captured.err.splitlines()[-1]
    assert "every point of" in err and "was refused" in err
    assert "(load_kg = 0, frequency_hz = 333): drive refused: " in err
    assert "Traceback" not in captured.err
    with read_results(out) as data:
        assert data["done"][()].all() and np.isnan(data["mean_step_rad"][()]).all()


def test_the_cli_runs_a_study_and_draws_its_heat_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from labrig.twin.heatmap import heat_map

    path, out = write(tmp_path, GRID), tmp_path / "g.h5"
    args = ["study", str(path), "--out", str(out), "--threads", "--workers", "1"]
    assert main([*args, "--plot", "n", "load_kg", "mean_step_rad"]) == 0
    assert "9/9 points done" in capsys.readouterr().out
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = heat_map(out, "n", "load_kg", "mean_step_rad")
    assert m.cells.shape == (3, 3)  # the grid's own values, not equal bins
    with read_results(out) as data:
        assert m.cells[2, 0] == data["mean_step_rad"][2]  # n = 16, 0 g
    assert np.isnan(m.cells[:, 2]).all()  # 3 g: refused, no cell


def test_an_interrupted_study_closes_its_cluster_and_its_file(tmp_path: Path) -> None:
    """Ctrl-C mid-study (KeyboardInterrupt from the progress callback, where the client
    waits): the cluster it started is closed, the file released with its done rows kept."""
    study = load_study(write(tmp_path, GRID))
    out = tmp_path / "s.h5"
    clients = []

    def interrupt(p: object) -> None:
        if getattr(p, "done", 0) >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt), cluster_client(None, 1, processes=False) as client:
        clients.append(client)
        run_study(study, out, client, interrupt)
    assert clients[0].status == "closed"
    assert clients[0].cluster.status.name == "closed"
    writer = StudyWriter(out, study)  # the lock was released
    try:
        assert 2 <= int(writer.done.sum()) < 9
    finally:
        writer.close()


def test_a_study_on_an_existing_scheduler_leaves_that_cluster_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from distributed import Client, LocalCluster

    path, out = write(tmp_path, GRID), tmp_path / "g.h5"
    with LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster:
        args = ["study", str(path), "--out", str(out), "--scheduler", cluster.scheduler_address]
        assert main(args) == 0
        assert "9/9 points done" in capsys.readouterr().out
        assert cluster.status.name == "running"  # only the study's client was closed
        with Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 1
        assert main([*args, "--workers", "2"]) == 2  # --workers is the local cluster's
