"""`labrig simulate` and `labrig reproduce` as a user runs them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from labrig.analysis.steps import CycleResult, StepStats
from labrig.cli.main import main
from labrig.simulation import simulate_cycles
from labrig.waveforms import SawtoothDrive
from sim_backend.physics import FrictionParams, phi0_rad, stick_shoot_step_rad

PARAM_NAMES = {
    "radius_m",
    "inertia_kg_m2",
    "contacts",
    "preload_n",
    "static_friction",
    "kinetic_friction",
    "load_kg",
    "load_arm_m",
    "stroke_m",
    "stroke_ref_v",
    "amplitude_v",
    "frequency_hz",
    "rise_s",
    "return_s",
    "n",
    "waveform",
}


def simulate_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main(["simulate", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    out = simulate_json(
        capsys, "--n", "8", "--load-g", "0.5", "--cycles", "3", "--set", "kinetic_friction=0.16"
    )
    assert set(out["params"]) >= PARAM_NAMES
    assert out["params"]["load_kg"] == pytest.approx(0.5e-3)
    assert out["params"]["kinetic_friction"] == 0.16
    assert out["params"]["n"] == 8 and out["params"]["waveform"] == "power"
    assert len(out["cycles"]) == 3
    assert {"step_rad", "overshoot_rad", "loss_rad", "mode"} <= set(out["cycles"][0])
    assert out["mean_velocity_rad_s"] == pytest.approx(out["mean_step_rad"] * 500.0)


def test_stick_shoot_step_matches_the_analytic_model(capsys: pytest.CaptureFixture[str]) -> None:
    out = simulate_json(capsys, "--n", "4", "--load-g", "1")
    expected = stick_shoot_step_rad(FrictionParams(load_kg=1e-3), 100.0, 1e-3, 4)
    assert out["mean_step_rad"] == pytest.approx(expected, rel=0.01)
    assert {c["mode"] for c in out["cycles"]} == {"stick-shoot"}


def test_backward_drive_steps_backward_by_the_same_amount(
    capsys: pytest.CaptureFixture[str],
) -> None:
    forward = simulate_json(capsys, "--n", "4")
    backward = simulate_json(capsys, "--n", "4", "--direction", "backward")
    # measured along the drive direction, so both are positive and equal without load
    assert backward["mean_step_rad"] == pytest.approx(forward["mean_step_rad"], rel=0.02)


def test_sawtooth_falls_short_of_the_ideal_step(capsys: pytest.CaptureFixture[str]) -> None:
    out = simulate_json(
        capsys, "--waveform", "sawtooth", "--rise-fraction", "0.99", "--load-g", "1"
    )
    assert out["mean_step_rad"] < phi0_rad(FrictionParams(), 100.0)
    assert out["params"]["rest_from_s"] - out["params"]["rise_s"] == pytest.approx(20e-6)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--load-g", "1", "--preload-n", "0.02"], "exceeds what preload_n=0.02 can hold"),
        (["--set", "foo=1"], "unknown physics parameter 'foo'"),
        (["--rate-hz", "333333"], "whole number"),
        (["--cycles", "0"], "cycles=0"),
        (["--n", "abc"], "invalid float value"),
        (["--preset", "nope"], "preset 'nope' is unknown"),
        # the saw-tooth's rise is a share of its period: a rise time would be ignored
        (["--waveform", "sawtooth", "--rise-s", "1e-3"], "--rise-s is not a parameter of the"),
    ],
)
def test_bad_values_exit_2_with_one_line(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        code = main(["simulate", *args])
    except SystemExit as exit_:  # argparse's own errors
        code = int(exit_.code or 0)
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_table_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--cycles", "2"]) == 0
    out = capsys.readouterr().out
    assert "mean step" in out and "µrad" in out and "mode stick-slip-shoot" in out


# 1.2 M samples: two blocks of cycles and a part (simulation.CHUNK_SAMPLES), with step losses
LONG_RUN = [
    "--waveform",
    "sawtooth",
    "--rise-fraction",
    "0.99",
    "--load-g",
    "1.5",
    "--cycles",
    "600",
]


def long_run_cycles() -> list[CycleResult]:
    return list(
        simulate_cycles(FrictionParams(load_kg=1.5e-3), SawtoothDrive(100.0, 500.0, 0.99), 1e6, 600)
    )


def test_json_is_as_json_dumps_writes_it_over_blocks(capsys: pytest.CaptureFixture[str]) -> None:
    """The rows, formatted a block at a time, are the text json.dumps(indent=2) gives the
    object, and its numbers are the cycles of `simulate_cycles`."""
    assert main(["simulate", "--json", *LONG_RUN]) == 0
    text = capsys.readouterr().out
    out = json.loads(text)
    assert text == json.dumps(out, indent=2) + "\n"
    want = long_run_cycles()
    assert {c.mode for c in want} == {"stick-slip"} and want[5].loss_rad > 0
    assert out["cycles"] == [
        {"index": c.index, "step_rad": c.step_rad, "overshoot_rad": c.overshoot_rad,
         "loss_rad": c.loss_rad, "mode": c.mode}
        for c in want
    ]  # fmt: skip
    assert out["mean_step_rad"] == StepStats.of(want).mean_step_rad


def test_table_rows_over_blocks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", *LONG_RUN]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[3:-2] == [
        f"{c.index:>5}  {c.step_rad * 1e6:>10.2f}  {c.overshoot_rad * 1e6:>14.2f}  "
        f"{c.loss_rad * 1e6:>10.2f}  {c.mode}"
        for c in long_run_cycles()
    ]


def test_json_spells_a_non_finite_number_as_json_dumps() -> None:
    """The fused loop refuses a non-finite displacement, but a row's text does not rely on
    it: NaN and ±Infinity, as json.dumps writes them."""
    from labrig.cli.simulate_cmd import _json_rows
    from labrig.simulation import CycleBlock

    block = CycleBlock(
        7,
        np.zeros(2),
        np.array([1e-4, math.nan]),
        np.array([math.inf, 0.0]),
        np.array([-math.inf, 2.5e-7]),
        np.array([0, 3]),
    )
    rows = [
        {"index": 7, "step_rad": 1e-4, "overshoot_rad": math.inf, "loss_rad": -math.inf,
         "mode": "stick-shoot"},
        {"index": 8, "step_rad": math.nan, "overshoot_rad": 0.0, "loss_rad": 2.5e-7,
         "mode": "slip-slip"},
    ]  # fmt: skip
    want = json.dumps({"cycles": rows}, indent=2).splitlines()[2:-2]
    assert _json_rows(block).splitlines() == want


def test_reproduce_writes_figures_data_and_passes_all_findings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["reproduce", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert out.count(" pass ") == 6, out
    assert code == 0
    for name in ("fig5", "fig7", "fig8", "fig10"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    with h5py.File(tmp_path / "reproduce.h5") as f:  # NeXus, SI: Fig. 10 the default plot
        fig10 = f[f.attrs["default"]]
        data = fig10[fig10.attrs["default"]]
        assert (fig10.attrs["NX_class"], data.attrs["NX_class"]) == ("NXentry", "NXdata")
        y = data[data.attrs["signal"]]
        assert y.attrs["units"] == "rad" and y.shape == (32,) and 150e-6 < y[()].max() < 220e-6
        assert list(data.attrs["axes"]) == ["x"] and data["x"][()].tolist() == list(range(1, 33))
        assert [str(a) for a in data.attrs["auxiliary_signals"]] == ["_0p5_g", "_1_g", "_1p5_g"]
        assert f["fig7/panel0/x"].attrs["units"] == "s" and f["fig5/panel0/x"][-1] == 1.5e-3
        assert all(bool(f[f"findings/finding_{k}"].attrs["passed"]) for k in "123456")
    from nexusformat.nexus.validate import validate_file

    assert validate_file(str(tmp_path / "reproduce.h5")) == (0, 0)  # nxcheck: (warnings, errors)
    assert main(["reproduce", "--out", str(tmp_path)]) == 2  # never overwrites
