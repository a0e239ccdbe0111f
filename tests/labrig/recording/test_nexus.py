"""Generic viewers find their way: `units` on every dataset, NeXus classes, a default plot."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

import labrig.recording
from labrig.cli.main import main
from labrig.recording import Recorder
from tests.labrig.paper_sequences import power_sweep
from tests.labrig.recording import example
from tests.labrig.recording.conftest import PROVENANCE, record

ROOT = Path(__file__).resolve().parents[3]


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def test_every_dataset_has_units(recorded: Callable[..., Path]) -> None:
    path = recorded(setups=[example.setup(channels=("ao0", "ao1")), example.setup(raw=False)])
    missing: list[str] = []
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda name, obj: (
                missing.append(name)
                if isinstance(obj, h5py.Dataset) and "units" not in obj.attrs
                else None
            )
        )
        physical = {k: _text(v.attrs["units"]) for k, v in f["session_0001/run_0001"].items()
                    if isinstance(v, h5py.Dataset)}  # fmt: skip
        rotor = f["session_0001/run_0001/sensor_rotor"]
        assert _text(rotor["displacement_m"].attrs["units"]) == "m"
        assert _text(rotor["time_s"].attrs["units"]) == "s"
        assert _text(f["session_0001/run_0001/drive_ao1/spa_v"].attrs["units"]) == "V"
        assert _text(f["session_0001/run_0001/steps/step_rad"].attrs["units"]) == "rad"
    assert missing == []
    texts = ("start_time", "end_time", "end_state", "end_reason", "ended_by")
    assert physical == dict.fromkeys(texts, "")


def test_a_single_run_session_defaults_to_rotor_displacement_vs_time(
    recorded: Callable[..., Path],
) -> None:
    with h5py.File(recorded(), "r") as f:
        assert _text(f.attrs["NX_class"]) == "NXroot"
        group: h5py.Group = f
        classes = []
        while "default" in group.attrs:
            group = group[_text(group.attrs["default"])]
            classes.append(_text(group.attrs["NX_class"]))
        assert classes == ["NXentry", "NXsubentry", "NXdata"]
        assert group.name == "/session_0001/run_0001/sensor_rotor"
        signal = group[_text(group.attrs["signal"])]
        (axis_name,) = [_text(a) for a in group.attrs["axes"]]
        assert signal.name.endswith("displacement_m") and axis_name == "time_s"
        assert signal.shape == group[axis_name].shape and signal.shape[0] > 0


def test_every_nxdata_group_names_datasets_that_exist(recorded: Callable[..., Path]) -> None:
    with h5py.File(recorded(setups=[example.setup(channels=("ao0", "ao1"))]), "r") as f:
        run = f["session_0001/run_0001"]
        nxdata = [g for g in run.values() if _text(g.attrs.get("NX_class", "")) == "NXdata"]
        assert sorted(g.name.rsplit("/", 1)[1] for g in nxdata) == [
            "drive_ao0",
            "drive_ao1",
            "sensor_rotor",
            "steps",
        ]
        for g in nxdata:
            assert "axes" in g.attrs, g.name
            names = [_text(g.attrs["signal"])]
            names += [_text(a) for a in g.attrs.get("axes", []) if _text(a) != "."]
            names += [_text(a) for a in g.attrs.get("auxiliary_signals", [])]
            for name in names:
                assert name in g and g[name].shape == g[names[0]].shape, (g.name, name)


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 x 3 sweep (load outermost) recorded by `labrig run` on the simulated rig."""
    folder = tmp_path_factory.mktemp("sweep")
    sequence = folder / "sweep.toml"
    sequence.write_text(
        power_sweep(6, [0.0, 1.0e-3], [4, 10, 16], rig=ROOT / "configs" / "sim.toml")
    )
    out = folder / "sweep.h5"
    assert main(["run", str(sequence), "--out", str(out), "--seed", "3"]) == 0
    return out


def test_a_sweep_defaults_to_mean_step_vs_n_one_curve_per_load(swept: Path) -> None:
    """The session's default plot is the sweep: mean step of each run against n (the
    parameter with most values), a curve per load, errors the spread of the run's steps."""
    with labrig.recording.open(swept) as rec:
        runs = [(r.parameters, r.steps) for r in rec.runs]
    with h5py.File(swept, "r") as f:
        session = f[_text(f.attrs["default"])]
        sweep = session[_text(session.attrs["default"])]
        assert _text(sweep.attrs["NX_class"]) == "NXdata" and sweep.name.endswith("/sweep")
        assert [_text(a) for a in sweep.attrs["axes"]] == ["n"]
        assert sweep["n"][()].tolist() == [4.0, 10.0, 16.0]
        curves = [_text(sweep.attrs["signal"])]
        curves += [_text(a) for a in sweep.attrs["auxiliary_signals"]]
        assert curves == ["load_kg_0", "load_kg_0p001"]
        assert _text(sweep["load_kg_0p001"].attrs["long_name"]) == "mean step at load_kg = 0.001 kg"
        assert len(runs) == 6
        for parameters, steps in runs:
            assert steps is not None and steps.count == 6
            load, n = parameters["load_kg"], parameters["n"]
            curve = curves[[0.0, 1e-3].index(load)]
            at = [4, 10, 16].index(n)
            assert sweep[curve][at] == pytest.approx(steps.mean_step_rad, rel=1e-12)
            assert sweep[f"{curve}_errors"][at] == pytest.approx(steps.std_step_rad, rel=1e-9)
            assert _text(sweep[curve].attrs["units"]) == "rad"
        # at n = 16 the heavier load steps less (Fig. 10)
        assert sweep["load_kg_0p001"][2] < 0.6 * sweep["load_kg_0"][2]


def test_the_sweep_is_nan_until_each_run_ends(tmp_path: Path) -> None:
    """Laid out before SWMR (no object may be added later), written as runs end."""
    setups = [example.setup(amplitude_v=a) for a in (80.0, 90.0, 100.0)]
    path = tmp_path / "partial.h5"
    with Recorder(path, example.session(*setups), provenance=PROVENANCE) as recorder:
        with recorder.start_run(example.start()) as run:
            run.add_cycles(list(example.steps().cycles))
            run.finish("complete")
        with h5py.File(path, "r", swmr=True, locking=False) as f:
            values = f["session_0001/sweep/mean_step"][()]
            assert values[0] == pytest.approx(example.steps().mean_step_rad)
            assert np.isnan(values[1:]).all()
        recorder.end_session(example.ended(3, 1))


def test_nxcheck_finds_no_error_and_only_the_documented_warnings(swept: Path) -> None:
    """nexusformat's checker (nxcheck) on a file `labrig run` recorded: no error, and every
    warning is one docs/hdf5-format.md lists (section "NeXus")."""
    from nexusformat.nexus.validate import logger, validate_file

    warned: list[str] = []  # "@attribute" or "field" (its name), per warning
    errors_seen: list[str] = []
    field = ""

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            nonlocal field
            message = record.getMessage().strip()
            if message.startswith("Field: "):
                field = message.removeprefix("Field: ").rsplit("/", 1)[1]
            elif record.levelno == logging.ERROR:
                errors_seen.append(message)
            elif record.levelno == logging.WARNING:
                warned.append(_kind(message, field))

    handler = Collect()
    logger.addHandler(handler)
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        warnings, errors = validate_file(str(swept))
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert (errors, errors_seen) == (0, [])
    assert warnings == len(warned)
    documented = (ROOT / "docs" / "hdf5-format.md").read_text(encoding="utf-8")
    section = documented.split("### nxcheck's warnings", 1)[1].split("\n## ", 1)[0]
    undocumented = sorted({k for k in warned if f"`{k}`" not in section})
    assert undocumented == []


def _kind(message: str, field: str) -> str:
    """A warning as docs/hdf5-format.md names it: the attribute or field it is about."""
    if message.startswith('"@'):
        return "@" + message[2:].split('"', 1)[0]
    if message.startswith("This field is not defined"):
        return field
    return message


def test_a_session_appended_to_a_2_0_file_marks_it_2_1(recorded: Callable[..., Path]) -> None:
    """A minor version only adds: the 2.0 session (no sweep) reads on beside the new one."""
    path = recorded(setups=[example.setup(amplitude_v=80.0), example.setup()])
    with h5py.File(path, "r+") as f:  # as labrig 2.0 left it
        f.attrs["labrig_format_version"] = "2.0"
        del f["session_0001/sweep"]
    record(path, [example.setup(amplitude_v=90.0), example.setup()], append=True)
    with h5py.File(path, "r") as f:
        assert f.attrs["labrig_format_version"] == "2.1"
        assert "sweep" not in f["session_0001"] and "sweep" in f["session_0002"]
    with labrig.recording.open(path) as rec:
        assert [r.status for r in rec.runs] == ["complete"] * 4
