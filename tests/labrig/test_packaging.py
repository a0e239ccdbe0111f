"""The bundled examples: found by a bare name where no such file is, and said when neither."""

from __future__ import annotations

from pathlib import Path

import pytest

from drivers.errors import ConfigError
from labrig.config import load_rig
from labrig.examples import bundled, resolve
from labrig.sequence import load_sequence

ROOT = Path(__file__).resolve().parents[2]


def test_the_bundled_examples_are_the_configs_folder() -> None:
    assert {p.resolve() for p in bundled("rig").values()} == {
        p.resolve() for p in (ROOT / "configs").glob("*.toml")
    }
    assert {p.resolve() for p in bundled("sequence").values()} == {
        p.resolve() for p in (ROOT / "configs" / "sequences").glob("*.toml")
    }


def test_a_bare_name_is_a_bundled_example_from_any_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert load_rig(Path("bench-emulated")).name == "emulated NI-6733 bench"
    sequence = load_sequence(Path("demo"))
    assert sequence.path == bundled("sequence")["demo"]
    assert sequence.rig_path is not None and sequence.rig_path.resolve() == bundled("rig")["sim"]


def test_a_file_of_that_name_comes_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("sim").write_text('name = "mine"\n', encoding="utf-8")
    assert load_rig(Path("sim")).name == "mine"
    assert resolve(Path("sub/demo"), "sequence") == Path("sub/demo")  # a path: never bundled


def test_neither_a_file_nor_a_bundled_name_lists_the_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as refused:
        load_sequence(Path("dmeo"))
    assert str(refused.value) == (
        "dmeo: no such file, nor a bundled sequence; "
        "bundled: demo, demo-20hz, identify-0g, identify-28, identify-check, paper-fig10, preload, "
        "sawtooth-load"
    )
    with pytest.raises(
        ConfigError,
        match=r"^bench: no such file, nor a bundled rig; bundled: "
        r"bench-emulated, .*sim$",
    ):
        load_rig(Path("bench"))
