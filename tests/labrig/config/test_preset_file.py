"""A rig's `[sim] preset = "FILE.toml"` (what `labrig identify --out` writes): found beside the
rig file whatever the working folder, read once at load, and inlined, so that the copy of the
rig config a recording keeps reads back without the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from drivers.errors import ConfigError
from labrig.config import load_rig, rig_from_text, to_toml
from labrig.config.resolve import physics_params

PRESET = "[sim.physics]\ninertia_kg_m2 = 2.5e-9\nstatic_friction = 0.21\n"


def rig_beside_its_preset(tmp_path: Path) -> Path:
    folder = tmp_path / "bench"
    folder.mkdir()
    (folder / "twin.toml").write_text(PRESET, encoding="utf-8")
    rig = folder / "rig.toml"
    rig.write_text('[sim]\npreset = "twin.toml"\nphysics = { static_friction = 0.2 }\n')
    return rig


def test_a_relative_preset_file_is_found_beside_the_rig_from_any_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rig = rig_beside_its_preset(tmp_path)
    monkeypatch.chdir(tmp_path)  # not the rig's folder
    config = load_rig(rig)
    params = physics_params(config.sim.preset, config.sim.physics)
    assert params.inertia_kg_m2 == 2.5e-9  # the file's
    assert params.static_friction == 0.2  # the rig's own override wins over the file
    assert config.sim.preset_file == str((rig.parent / "twin.toml").resolve())


def test_the_recorded_rig_config_reads_back_after_the_preset_file_is_gone(
    tmp_path: Path,
) -> None:
    rig = rig_beside_its_preset(tmp_path)
    config = load_rig(rig)
    recorded = to_toml(config)  # what a recording keeps (reader: rig_config_toml)
    (rig.parent / "twin.toml").unlink()
    again = rig_from_text(recorded, "run 1 rig config")
    assert physics_params(again.sim.preset, again.sim.physics) == physics_params(
        config.sim.preset, config.sim.physics
    )
    assert again.sim.preset_file == config.sim.preset_file  # where it came from, on record
    # the file's own values apart from the rig's overrides (what labrig identify holds)
    assert again.sim.preset_physics == {"inertia_kg_m2": 2.5e-9, "static_friction": 0.21}


def test_preset_physics_without_its_file_is_refused(tmp_path: Path) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text("[sim.preset_physics]\npreload_n = 0.08\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="set when the rig is loaded") as refused:
        load_rig(rig)
    assert "\n" not in str(refused.value)


def test_a_missing_preset_file_is_one_line_naming_the_rig(tmp_path: Path) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text('[sim]\npreset = "nowhere.toml"\n', encoding="utf-8")
    with pytest.raises(ConfigError) as missing:
        load_rig(rig)
    message = str(missing.value)
    assert message.startswith(f"{rig}: sim.preset:") and "nowhere.toml" in message
    assert "\n" not in message
