"""Odd argument lists for every command: a non-zero exit and one line, never a traceback."""

from __future__ import annotations

import platform
import tempfile
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from labrig import __version__
from labrig.cli import simulate_cmd
from labrig.cli.main import CRASH_DIR_ENV, EXIT_INTERNAL, build_parser
from labrig.config import load_rig
from tests.fuzz.cli import FUZZ_CLI, assert_refused, run_cli

# numpy's overflow and invalid-value warnings are errors here: none may reach the user
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")
ROOT = Path(__file__).resolve().parents[2]
RECORDING = str(ROOT / "tests" / "fixtures" / "format-v1.h5")
SIM_RIG = ROOT / "configs" / "sim.toml"
NUMBERS = ["-1", "0", "nan", "inf", "-inf", "1e999", "abc", "", "1.5", "99999999999999999999"]
WORDS = st.one_of(st.sampled_from(NUMBERS), st.text(max_size=6))
# Each command's options, so the fuzzer reaches the command and not only argparse.
OPTIONS = {
    "inspect": [RECORDING, "--run", "--json"],
    "export": [RECORDING, "--run", "--csv", "--data", "--stream", "sensor", "steps"],
    "replay": [RECORDING, "--run", "--preset"],
    "simulate": ["--n", "--load-g", "--json", "--preset", "--cycles"],
    "config": ["check", "missing.toml"],
    "run": ["missing.toml", "--rig", "--out", "--seed", "--append", "--json"],
    "identify": [RECORDING, "--runs", "--out", "--json"],
    "study": ["missing.toml", "--workers", "--scheduler", "--out", "--plot"],
}


@FUZZ_CLI
@given(data=st.data())
def test_odd_arguments_are_refused_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, data: st.DataObject
) -> None:
    monkeypatch.chdir(tmp_path)  # an export or run that succeeds writes here, not in the repo
    command = data.draw(st.sampled_from(sorted(OPTIONS)))
    words = st.one_of(st.sampled_from(OPTIONS[command]), WORDS, st.just("--frobnicate"))
    argv = [command, *data.draw(st.lists(words, max_size=5))]
    outcome = run_cli(argv)
    assert "Traceback" not in outcome.err
    if outcome.code != 0:
        assert_refused(outcome)


@pytest.mark.parametrize(
    "argv",
    [
        ["inspect", RECORDING, "--run", "-1"],
        ["inspect", RECORDING, "--run", "nan"],
        ["export", RECORDING, "--run", "0", "--csv", "x.csv"],
        ["replay", RECORDING, "--run", "99"],
        ["simulate", "--n", "nan"],
        ["simulate", "--n", "-1"],
        ["simulate", "--n", "inf"],
        ["simulate", "--load-g", "1e999"],
        ["run", "missing.toml"],
        ["run", "--seed", "x", "missing.toml"],
        ["config", "check"],
        ["identify", RECORDING, "--runs", "nan"],
        ["study", "missing.toml"],
        ["tune", "--load-g", "nan"],
        ["tune", "--load-g", "-1"],
        ["tune", "--load-g", "1", "--objective", "speed"],
        ["move", "--to", "nan"],
        ["move", "--to", "1e999"],
        ["move"],
        ["where", "--rig", "missing.toml"],
        ["inspect"],
        ["--frobnicate"],
    ],
)
def test_known_bad_arguments_exit_non_zero_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, argv: list[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert_refused(run_cli(argv))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "naming"),
    [
        (["--frequency-hz", "1e-6"], "frequency_hz=1e-06 is not allowed: it must be a number"),
        (["--frequency-hz", "0.05"], "2e+07 samples a period"),  # 20 s periods
        (["--cycles", "100000000000"], "cycles=100000000000 is not allowed"),
        (["--frequency-hz", "1e-320"], "frequency_hz=1e-320 is not allowed"),  # OverflowError
        (["--amplitude-v", "1e308"], "amplitude_v=1e+308 is not allowed"),  # steps of NaN µrad
        (["--rise-s", "1e-320"], "rise_s=1e-320 is not allowed"),
    ],
)
def test_simulate_refuses_a_drive_too_long_to_hold(argv: list[str], naming: str) -> None:
    try:
        outcome = run_cli(["simulate", *argv])
    except (MemoryError, OverflowError) as exc:  # the traceback a user sees
        pytest.fail(f"{type(exc).__name__}: {exc}")
    assert_refused(outcome, code=2, naming=naming)


def test_an_internal_error_is_one_line_a_distinct_code_and_a_saved_traceback(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The crash log holds what a bug report needs: version, command line, the config files
    read, platform, then the traceback; tests/conftest.py points $LABRIG_CRASH_DIR here."""

    def broken(args: object) -> int:  # a bug inside a command, after the rig was read
        load_rig(SIM_RIG)
        raise RuntimeError("the integrator\nbroke")

    monkeypatch.setattr(simulate_cmd, "run_simulate", broken)
    line = assert_refused(
        run_cli(["simulate", "--cycles", "3"]),
        code=EXIT_INTERNAL,
        naming="labrig: internal error: RuntimeError: the integrator broke (details in ",
    )
    log = Path(line.removesuffix(")").rpartition("details in ")[2])
    assert log.parent == tmp_path and log.name.startswith("labrig-crash-")
    header, _, trace = log.read_text(encoding="utf-8").partition("\n\n")
    lines = header.splitlines()
    assert lines[0] == f"labrig {__version__}"
    assert lines[1] == "command: labrig simulate --cycles 3"
    assert lines[2].startswith("config files: ") and str(SIM_RIG.resolve()) in lines[2]
    assert lines[3] == (
        f"python {platform.python_version()} ({platform.python_implementation()}) "
        f"on {platform.platform()}"
    )
    assert lines[4].startswith("time: 20")
    assert trace.startswith("Traceback") and "in broken" in trace
    assert trace.rstrip().endswith("RuntimeError: the integrator\nbroke")
    assert f"{EXIT_INTERNAL} internal error" in " ".join(build_parser().format_help().split())


def test_without_a_crash_folder_the_log_goes_to_the_temp_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(args: object) -> int:
        raise RuntimeError("a bug")

    monkeypatch.setattr(simulate_cmd, "run_simulate", broken)
    monkeypatch.delenv(CRASH_DIR_ENV)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "temp"))
    (tmp_path / "temp").mkdir()
    line = assert_refused(run_cli(["simulate"]), code=EXIT_INTERNAL)
    (log,) = (tmp_path / "temp").iterdir()
    assert log.name.startswith("labrig-crash-") and str(log) in line


def test_an_internal_error_is_no_refusal_unless_asked_for(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(args: object) -> int:
        raise RuntimeError("a bug")

    monkeypatch.setattr(simulate_cmd, "run_simulate", broken)
    outcome = run_cli(["simulate"])
    with pytest.raises(AssertionError):
        assert_refused(outcome)  # a fuzz test that meets a bug must fail
    assert_refused(outcome, code=EXIT_INTERNAL)
