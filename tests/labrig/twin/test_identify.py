"""`labrig identify` against recordings of the simulated bench with physics it is not told.

The runs are recorded through `labrig run` on the simulated rig with all its devices (DAQ
quantisation, amplifier slew and bandwidth, SPA resonance, capaNCDT noise and quantisation);
the rig's [sim.physics] holds the truth, which identify must not read (it fits as on a real
bench, from the preset and the steps). Numbers checked are those a physicist would: the static
and kinetic friction torques M_s = N·F·f_s·R, M_k = N·F·f_d·R, the rotor inertia and the
stroke within 2 %, the steps of drives not fitted on within 3 %, and at 0 g only the ratios
(M_k/I within 2 %, M_s/I within 5 %: only the two runs with n >= 20 slip in the rise there).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from labrig.cli.main import main
from labrig.config import load_rig
from labrig.config.resolve import physics_params
from labrig.twin import identify as ident
from sim_backend.physics import PRESETS
from tests.labrig.paper_sequences import power_sweep

ROOT = Path(__file__).resolve().parents[3]
SEQUENCES = ROOT / "configs" / "sequences"
# each 7.5-10 % from the paper preset the fit starts from (over 3x the 2 % it is held to) and
# between identify's start scales (`START_SCALES`), so a fit that left one where it began fails
HIDDEN = {
    "static_friction": 0.185,
    "kinetic_friction": 0.165,
    "inertia_kg_m2": 1.9e-9,
    "stroke_m": 2.1e-7,
}
TRUE = PRESETS["paper"].with_values(**HIDDEN)
FIT_NS = [3, 8, 14, 22]


def _rig(folder: Path, **extra: object) -> Path:
    text = (ROOT / "configs" / "sim.toml").read_text(encoding="utf-8")
    lines = "".join(f"{k} = {v!r}\n" for k, v in {**HIDDEN, **extra}.items())
    rig = folder / "hidden.toml"
    rig.write_text(text.replace("[sim.physics]", "[sim.physics]\n" + lines, 1), encoding="utf-8")
    return rig


def _record(folder: Path, sequence: Path, name: str) -> Path:
    out = folder / f"{name}.h5"
    code = main(["run", str(sequence), "--rig", str(folder / "hidden.toml"), "--out", str(out)])
    assert out.exists(), code
    return out


def _fit_sequence(folder: Path, loads: list[float]) -> Path:
    path = folder / f"fit-{len(loads)}.toml"
    path.write_text(power_sweep(6, loads, FIT_NS, rig=folder / "hidden.toml"), "utf-8")
    return path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("identify")
    _rig(folder)
    return {
        "fit": _record(folder, SEQUENCES / "identify-28.toml", "fit"),
        "zero": _record(folder, SEQUENCES / "identify-0g.toml", "zero"),
        "check": _record(folder, SEQUENCES / "identify-check.toml", "check"),
    }


@pytest.fixture(scope="module")
def identified(recorded: dict[str, Path]) -> ident.Identification:
    return ident.identify(recorded["fit"])


def test_recovers_the_friction_torques_inertia_and_stroke(
    identified: ident.Identification,
) -> None:
    true = {
        "static_torque_n_m": TRUE.static_torque_n_m,
        "kinetic_torque_n_m": TRUE.kinetic_torque_n_m,
        "inertia_kg_m2": TRUE.inertia_kg_m2,
        "stroke_m": TRUE.stroke_m,
    }
    found = {e.name: e for e in identified.estimates}
    assert set(found) == set(true)
    for name, value in true.items():
        assert found[name].value == pytest.approx(value, rel=0.02), name
        assert 0 < found[name].relative < 0.02, name  # the data carry every one of them
        start = getattr(identified.base, name)  # the preset's: the fit moved it the way there
        assert abs(found[name].value - start) > 0.05 * start, name
    assert identified.params.static_friction == pytest.approx(0.185, rel=0.02)
    assert identified.params.kinetic_friction == pytest.approx(0.165, rel=0.02)
    cov = identified.covariance
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_predicts_the_steps_of_drives_it_was_not_fitted_on(
    identified: ident.Identification, recorded: dict[str, Path]
) -> None:
    data, _ = ident.read_runs(recorded["check"])
    measured = np.array([r.step_rad for r in data])
    predicted = ident.predict(identified.base, identified.values, data)
    assert len(data) == 6
    np.testing.assert_allclose(predicted, measured, rtol=0.03)


SAWTOOTH = """
rig = "{rig}"
[drive]
waveform = "sawtooth"
amplitude_v = 100.0
frequency_hz = 500.0
rise_fraction = 0.99
[run]
cycles = 20
[sweep]
mode = "grid"
load_kg = [1.5e-3]
frequency_hz = [500.0, 1000.0]
"""


def test_a_sawtooths_first_cycle_is_left_out_on_both_sides(
    recorded: dict[str, Path], tmp_path: Path
) -> None:
    """A sawtooth has no rest: its first cycle, from rest, is ~27 % over the next ones at
    1.5 g, which repeat. The model at the hidden truth gives the measured mean step of cycles
    1..19 within 3 of its sigmas (2-3 %; the model's two cycles from rest met against all 20
    measured were 11 % over at 500 Hz, 3.8 sigmas)."""
    sequence = tmp_path / "saw.toml"
    sequence.write_text(SAWTOOTH.format(rig=recorded["fit"].parent / "hidden.toml"), "utf-8")
    data, config = ident.read_runs(_record(recorded["fit"].parent, sequence, "saw"))
    assert [r.drive.frequency_hz for r in data] == [500.0, 1000.0]  # type: ignore[attr-defined]
    base = ident.rig_physics(config)
    truth = {n: getattr(TRUE, n) for n in ident.NAMES}
    measured = np.array([r.step_rad for r in data])
    sigma = np.array([r.sigma_rad for r in data])
    assert np.all(sigma < 0.03 * measured)  # the sensor's noise on a 0.1 mrad step
    assert np.all(abs(ident.predict(base, truth, data) - measured) < 3 * sigma)


def test_a_drive_whose_cycles_do_not_repeat_is_refused(
    recorded: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A 20 kHz sawtooth at 0 g: the rotor never stops, each cycle's step still changes after
    the first, so a mean step depends on how many cycles were run: refused, not fitted."""
    text = SAWTOOTH.format(rig=recorded["fit"].parent / "hidden.toml")
    text = text.replace("rise_fraction = 0.99", "rise_fraction = 0.5").replace(
        "cycles = 20", "cycles = 4"
    )
    text = text.replace("load_kg = [1.5e-3]", "load_kg = [0.0]").replace(
        "[500.0, 1000.0]", "[20e3]"
    )
    sequence = tmp_path / "fast.toml"
    sequence.write_text(text, "utf-8")
    out = _record(recorded["fit"].parent, sequence, "fast")
    capsys.readouterr()
    assert main(["identify", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cycles still change after the first" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("second_rad", "third_rad", "said"),
    [
        (0.0, 1.2e-6, "the second does not move, the third steps 1.2e-06 rad"),  # no ratio
        (2.0e-4, 2.2e-4, "+10 % from the second to the third"),
        (2.0e-4, 2.0002e-4, None),  # 0.1 %: within REPEAT_TOLERANCE (0.2 %)
        (0.0, 0.0, None),  # a drive that does not move repeats
    ],
)
def test_the_refusal_says_how_the_modelled_cycles_change(
    second_rad: float, third_rad: float, said: str | None
) -> None:
    """The one line of a drive whose modelled cycles still change: a second cycle that did not
    move (a rotor that starts in the third) has no ratio, and no ZeroDivisionError either."""
    assert ident._cycle_change(second_rad, third_rad) == said


def test_the_preset_it_writes_is_the_identified_physics(
    identified: ident.Identification,
    recorded: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    preset = tmp_path / "twin.toml"
    assert main(["identify", str(recorded["fit"]), "--out", str(preset)]) == 0
    assert physics_params(str(preset), {}) == identified.params
    assert [p.name for p in tmp_path.iterdir()] == ["twin.toml"]  # written beside, renamed
    # [sim] preset = "path.toml" in a rig config, and labrig simulate --preset PATH
    rig = tmp_path / "rig.toml"
    rig.write_text(f'[sim]\npreset = "{preset.as_posix()}"\n', encoding="utf-8")
    config = load_rig(rig)
    assert physics_params(config.sim.preset, config.sim.physics) == identified.params
    capsys.readouterr()
    assert main(["simulate", "--preset", str(preset), "--n", "8", "--cycles", "1", "--json"]) == 0
    params = json.loads(capsys.readouterr().out)["params"]
    assert params["inertia_kg_m2"] == identified.params.inertia_kg_m2
    import tomllib

    record = tomllib.loads(preset.read_text(encoding="utf-8"))["identify"]
    assert record["file"] == str(recorded["fit"]) and record["runs"] == list(range(1, 29))
    assert {"preload_n", "spa_resonance_hz"} <= set(record["not_identified"])
    assert np.array(record["covariance"]["matrix"]).shape == (4, 4)


def test_zero_load_only_fixes_ratios_and_refuses_the_inertia(
    recorded: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    preset = tmp_path / "zero.toml"
    assert main(["identify", str(recorded["zero"]), "--json", "--out", str(preset)]) == 2
    out, err = capsys.readouterr()
    assert not preset.exists()
    assert "every run is at 0 g" in err and "not the inertia" in err and err.count("\n") == 1
    report = json.loads(out)
    assert report["inertia_identified"] is False
    found = report["identified"]
    assert "inertia_kg_m2" not in found
    i = TRUE.inertia_kg_m2
    ratio_s = found["static_torque_per_inertia_rad_s2"]["value"]
    ratio_k = found["kinetic_torque_per_inertia_rad_s2"]["value"]
    # M_k/I from every run's overshoot; M_s/I from the two that slip in the rise (n >= 20)
    assert ratio_k == pytest.approx(TRUE.kinetic_torque_n_m / i, rel=0.02)
    assert ratio_s == pytest.approx(TRUE.static_torque_n_m / i, rel=0.05)


def test_the_step_is_a_staircase_in_static_friction(recorded: dict[str, Path]) -> None:
    """Why `DIFF_STEP` spans stairs: in stick-slip-shoot mode (n = 20 at 1 g, n* ~ 7) a
    stuck rotor breaks free only at a sample-interval start, so a change of M_s by 1e-7 of
    it leaves the step exactly as it was, and over +-10 % the step takes a few values only,
    each over a stair of ~2 % of M_s."""
    data, config = ident.read_runs(recorded["fit"], [20])
    run, base = data[0], ident.rig_physics(config)
    assert run.load_kg == pytest.approx(1e-3) and run.drive.n == 20  # type: ignore[attr-defined]

    def step(scale: float) -> float:
        values = {"static_torque_n_m": base.static_torque_n_m * scale}
        return float(ident.predict(base, values, data)[0])

    assert step(1 + 1e-7) == step(1.0) == step(1 - 1e-7)
    stairs = {step(scale) for scale in np.linspace(0.9, 1.1, 21)}
    assert 3 <= len(stairs) <= 15
    assert (max(stairs) - min(stairs)) > 0.05 * step(1.0)  # M_s matters, in stairs


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--runs", "99"], "no run 99"),
        (["--runs", "1-99999999999"], "more than 100000 runs"),
        (["--runs", "x"], "expected run numbers"),
        (["--runs", "1-2"], "cannot fix"),
        (["--runs", "15-21"], "every run is at one load (1 g)"),
        (["--out", "twin.txt"], "must end in .toml"),
    ],
)
def test_bad_input_is_one_line(
    recorded: dict[str, Path],
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    said: str,
) -> None:
    try:
        code = main(["identify", str(recorded["fit"]), *argv])
    except SystemExit as refused:  # argparse's own refusal of --runs, as the command gives it
        code = int(str(refused.code))
    assert code == 2
    err = capsys.readouterr().err
    assert said in err and err.count("\n") == 1


def test_an_existing_out_file_is_refused_and_left_as_it_was(
    recorded: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--out a rig config (it ends in .toml too) is refused before the fit, not replaced."""
    rig = tmp_path / "sim.toml"
    rig.write_text("[sim]\nseed = 3\n", encoding="utf-8")
    assert main(["identify", str(recorded["fit"]), "--out", str(rig)]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and err.count("\n") == 1
    assert rig.read_text(encoding="utf-8") == "[sim]\nseed = 3\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim.toml"]  # no part file left


def test_runs_without_cycles_and_files_without_runs_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the sensor's samples lost throughout: the run is recorded, it measures no cycle
    _rig(tmp_path)
    rig = tmp_path / "hidden.toml"
    text = rig.read_text(encoding="utf-8")
    faults = "[faults]\nsensor_dropout_at_s = 0.0\nsensor_dropout_s = 100.0"
    rig.write_text(text.replace("[faults]", faults, 1), encoding="utf-8")
    sequence = _fit_sequence(tmp_path, [0.0])
    out = tmp_path / "blind.h5"
    main(["run", str(sequence), "--rig", str(rig), "--out", str(out)])
    capsys.readouterr()
    assert main(["identify", str(out)]) == 2
    err = capsys.readouterr().err
    assert "has a measured cycle" in err and err.count("\n") == 1
    not_a_recording = tmp_path / "empty.h5"
    import h5py

    h5py.File(not_a_recording, "w").close()
    assert main(["identify", str(not_a_recording)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_a_rigs_preset_file_is_what_it_holds(tmp_path: Path) -> None:
    """A simulated rig naming its preset file (its only way to tell identify its preload, load
    arm and resonance: its own [sim.physics] is the hidden truth; a real rig's [sim.physics]
    is what its user states, test_identify_emulated): the recording's rig copy has the file
    inlined into [sim.physics] with the hidden truth, yet identify holds (and starts from) the
    file's values, not the paper's nor the hidden ones."""
    bench = {"preload_n": 0.08, "load_arm_m": 0.003, "spa_resonance_hz": 80e3}
    own = "".join(f"{k} = {v!r}\n" for k, v in bench.items())
    (tmp_path / "bench.toml").write_text("[sim.physics]\n" + own, encoding="utf-8")
    rig = _rig(tmp_path)
    text = rig.read_text(encoding="utf-8").replace('preset = "paper"', 'preset = "bench.toml"')
    rig.write_text(text, encoding="utf-8")
    sequence = _fit_sequence(tmp_path, [0.0])
    short = sequence.read_text(encoding="utf-8").replace("n = [3, 8, 14, 22]", "n = [8]")
    sequence.write_text(short.replace("cycles = 6", "cycles = 2"), encoding="utf-8")
    data, config = ident.read_runs(_record(tmp_path, sequence, "bench"))
    held = ident.rig_physics(config)
    assert {k: getattr(held, k) for k in bench} == bench
    assert data[0].preload_n == 0.08
    start = {k: getattr(held, k) for k in HIDDEN}
    assert start == {k: getattr(PRESETS["paper"], k) for k in HIDDEN}  # not the hidden truth


def test_a_fixed_load_is_read_from_the_sequence(tmp_path: Path) -> None:
    """A load in the sequence's [physics] (one weight for the whole session, as each session
    of a recording through the real drivers has) is not among the run's parameters: identify
    reads it from the recorded sequence, not as 0 g."""
    _rig(tmp_path)
    text = _fit_sequence(tmp_path, [0.0]).read_text(encoding="utf-8")
    sequence = tmp_path / "fixed.toml"
    fixed = text.replace('mode = "grid"\nload_kg = [0.0]\n', "").replace(
        "[sweep]", "[physics]\nload_kg = 1e-3\n[sweep]"
    )
    sequence.write_text(fixed.replace("n = [3, 8, 14, 22]", "n = [3, 8]"), encoding="utf-8")
    data, _ = ident.read_runs(_record(tmp_path, sequence, "fixed"))
    assert [r.load_kg for r in data] == [1e-3, 1e-3]
