"""`labrig identify` on runs recorded through the real drivers against `labrig emulate`.

The runs go through NI AO over gRPC (the unmodified nidaqmx client), the capaNCDT's analog
output read on an emulated NI AI card and the MX200's lines; the emulator holds the hidden
physics (test_identify's hidden motor, and a load hung at 2.5 mm, not at the 2 mm contact
radius). Each load is its own emulator session, as on a real bench. The rig `labrig run` gets
is a real rig: its [sim.physics] states only the load arm, as the bench's user knows it, and
identify must hold what it states (issue 17's "identify ignores a real rig's sim.physics").

Checked as on the simulated bench (test_identify): the static and kinetic friction torques,
the inertia and the stroke within 2 %, the steps of drives not fitted on (other n, 400 Hz)
within 3 %, and 0 g-only runs refused for the inertia. Two loads (0 and 1 g, one emulator
session each) with identify-28's seven base numbers, 20 cycles a run, are the fewest that
identified within 2 % at five of six noise seeds of the emulated bench (docs/twin.md): at
this seed M_s +1.1 %; at the sixth -2.3 %, where chi2 is 0.461 against 0.456 at the truth
(only the runs that slip in the rise see M_s, in stairs: the data cannot tell them apart).
Four base numbers a load left M_s at -12 % at one seed of three. The recording costs ~10 s
(two emulator starts, 18 runs of 20 cycles), the fit ~3 s.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from drivers.errors import ConfigError
from labrig import recording
from labrig.cli.main import main
from labrig.config import rig_from_text
from labrig.twin import identify as ident
from sim_backend.physics import PRESETS
from tests.labrig.emulation import rig_text
from tests.labrig.twin.emulated_sessions import record
from tests.labrig.twin.test_identify import HIDDEN

ARM_M = 2.5e-3  # the load's lever arm on this bench: identify knows it from the rig only
WORLD = {**HIDDEN, "load_arm_m": ARM_M}
TRUE = PRESETS["paper"].with_values(**WORLD)
LOADS_KG = (0.0, 1.0e-3)
FIT_NS = (3, 5, 8, 12, 16, 20, 24)  # at 500 Hz (Fig. 10's drive), identify-28's
CHECK_NS = (6, 18)  # at 400 Hz: drives not fitted on
CYCLES = 20


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    ns = [*FIT_NS, *CHECK_NS]
    hz = [500.0] * len(FIT_NS) + [400.0] * len(CHECK_NS)
    sweep = f'[sweep]\nmode = "zip"\nn = {ns}\nfrequency_hz = {hz}\n'
    folder = tmp_path_factory.mktemp("emulated")
    return record(folder, WORLD, {"load_arm_m": ARM_M}, LOADS_KG, sweep, CYCLES)


def _runs(file: Path, frequency_hz: float, loads_kg: tuple[float, ...] = LOADS_KG) -> list[int]:
    """The numbers of the runs at ``frequency_hz`` and one of ``loads_kg``."""
    with recording.open(file) as rec:
        return [
            r.number
            for r in rec.runs
            if r.parameters["frequency_hz"] == frequency_hz
            and r.sequence["physics"]["load_kg"] in loads_kg
        ]


@pytest.fixture(scope="module")
def identified(recorded: Path) -> ident.Identification:
    return ident.identify(recorded, _runs(recorded, 500.0))


def test_the_runs_went_through_the_real_drivers(recorded: Path) -> None:
    with recording.open(recorded) as rec:
        assert len(rec.runs) == len(LOADS_KG) * (len(FIT_NS) + len(CHECK_NS))
        for run in rec.runs:
            assert run.end_state == "complete"
            assert [d.backend for d in run.devices] == ["nidaqmx", "mx200", "ni-ai"]
            assert "gRPC" in run.devices[0].address
    with recording.open(recorded) as rec:  # the operator confirmed each session's load
        confirmed = [r.parameters.get("load_kg_confirmed") for r in rec.runs]
    first = [i * (len(FIT_NS) + len(CHECK_NS)) for i in range(len(LOADS_KG))]
    assert [confirmed[i] for i in first] == list(LOADS_KG)


def test_recovers_the_friction_torques_inertia_and_stroke(
    identified: ident.Identification,
) -> None:
    found = {e.name: e for e in identified.estimates}
    assert set(found) == set(ident.NAMES)
    for name in ident.NAMES:
        true = getattr(TRUE, name)
        assert found[name].value == pytest.approx(true, rel=0.02), name
        assert 0 < found[name].relative < 0.02, name
        start = getattr(identified.base, name)  # the paper preset's: the fit moved it
        assert abs(found[name].value - start) > 0.05 * start, name


def test_the_load_arm_the_rig_states_is_held(
    identified: ident.Identification, recorded: Path
) -> None:
    """The rig's [sim.physics] load_arm_m is what identify holds: with the 2 mm it would
    take without it (the contact radius), the true motor's 1 g steps at n >= 8, where the
    load's torque is what stops the rotor, are over 10 % off."""
    assert identified.base.load_arm_m == ARM_M
    data, config = ident.read_runs(recorded, _runs(recorded, 500.0, (1.0e-3,)))
    truth = {n: getattr(TRUE, n) for n in ident.NAMES}
    measured = [r.step_rad for r in data]
    held = ident.predict(ident.rig_physics(config), truth, data)
    assert held == pytest.approx(measured, rel=0.03)
    unstated = dataclasses.replace(config, sim=dataclasses.replace(config.sim, physics={}))
    at_radius = ident.predict(ident.rig_physics(unstated), truth, data)
    slipping = [r.drive.n >= 8 for r in data]  # type: ignore[attr-defined]
    assert min(abs(at_radius / measured - 1)[slipping]) > 0.10


def test_identify_says_what_it_held(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fit = ",".join(map(str, _runs(recorded, 500.0)))
    assert main(["identify", str(recorded), "--runs", fit]) == 0
    held = capsys.readouterr().out.splitlines()
    said = next(line for line in held if line.startswith("not identified, held"))
    assert "preload_n 0.06 N" in said and "load_arm_m 0.0025 m" in said  # the rig's, stated


def test_predicts_the_steps_of_drives_it_was_not_fitted_on(
    identified: ident.Identification, recorded: Path
) -> None:
    data, _ = ident.read_runs(recorded, _runs(recorded, 400.0))
    assert len(data) == len(LOADS_KG) * len(CHECK_NS)
    measured = [r.step_rad for r in data]
    predicted = ident.predict(identified.base, identified.values, data)
    assert predicted == pytest.approx(measured, rel=0.03)


def test_zero_load_only_is_refused_for_the_inertia(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    zero = ",".join(map(str, _runs(recorded, 500.0, (0.0,))))
    assert main(["identify", str(recorded), "--runs", zero, "--json"]) == 2
    out, err = capsys.readouterr()
    assert "every run is at 0 g" in err and "not the inertia" in err and err.count("\n") == 1
    report = json.loads(out)
    assert report["inertia_identified"] is False and "inertia_kg_m2" not in report["identified"]
    ratio_k = report["identified"]["kinetic_torque_per_inertia_rad_s2"]["value"]
    assert ratio_k == pytest.approx(TRUE.kinetic_torque_n_m / TRUE.inertia_kg_m2, rel=0.02)


def _real_rig(tmp_path: Path, physics: str) -> str:
    return rig_text("bench-emulated.toml", tmp_path) + f"\n[sim.physics]\n{physics}\n"


def test_a_real_rigs_physics_is_what_it_states(tmp_path: Path) -> None:
    """A real rig's [sim.physics] gives identify the bench's preload, resonance and load arm
    (held) and a stroke to start from; [motor] its contact radius."""
    text = _real_rig(tmp_path, "preload_n = 0.08\nspa_resonance_hz = 80e3\nstroke_m = 2.2e-7")
    held = ident.rig_physics(rig_from_text(text, "rig.toml"))
    assert (held.preload_n, held.spa_resonance_hz, held.stroke_m) == (0.08, 80e3, 2.2e-7)
    assert held.radius_m == held.load_arm_m == 2e-3  # motor.contact_radius_m
    plain = ident.rig_physics(rig_from_text(_real_rig(tmp_path, ""), "rig.toml"))
    assert plain.stroke_m == pytest.approx(2.34e-9 * 100)  # motor.stroke_m_per_v at 100 V


@pytest.mark.parametrize(
    ("physics", "said"),
    [
        ("radius_m = 3e-3", "sim.physics.radius_m = 0.003 m contradicts motor.contact_radius_m"),
        ("preload = 0.08", "sim.physics: unknown physics parameter 'preload'"),
        ("static_friction = -1.0", "sim.physics:"),
    ],
)
def test_a_real_rigs_physics_that_cannot_be_held_is_one_line(
    tmp_path: Path, physics: str, said: str
) -> None:
    config = rig_from_text(_real_rig(tmp_path, physics), "rig.toml")
    with pytest.raises(ConfigError) as refused:
        ident.rig_physics(config, "out.h5 run 1 rig config")
    assert str(refused.value).startswith("out.h5 run 1 rig config: ")
    assert said in str(refused.value) and "\n" not in str(refused.value)
