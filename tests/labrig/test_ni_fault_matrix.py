"""The NI-6733's safe state under a fault at every RPC of the AO path (issue 12, "Done means").

Each case is one `labrig run` (the CLI's entry point, in this process) over the NI gRPC
emulator `labrig emulate` serves (`serve_rig`), on a backward drive that rests at 5 V at the
DAQ (100 V at the SPAs), so that every run ends with a release to do. One RPC fails at the
call the same run makes it without faults (a census run finds the call numbers): gRPC
UNAVAILABLE once, a DAQmx error once, the link gone for good from there on, or the call done
on the card and its reply lost (docs/ni-grpc-emulator.md, "RPC faults"). What the DAC holds is
asserted from the emulator's own record (`server.dac_v`, `server.dac_finite_v`), never from
the driver's belief:

- after a one-shot fault the DAC ends at 0 V and labrig says so (a retry passes the fault);
- with the link gone it ends at 0 V, or labrig says "output level UNKNOWN" in its last line,
  its exit code and the file; never "outputs at 0 V" with the DAC elsewhere;
- every release steps toward 0 V only, by at most ``safety.release_max_step_v``.
"""

from __future__ import annotations

import sys
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import labrig.recording
from labrig.cli.emulate_cmd import serve_rig
from labrig.cli.main import main
from labrig.config import load_rig
from sim_backend.emulators.ni_grpc import INJECTED_UNAVAILABLE, Call
from tests.labrig.emulation import rig_text

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="the 61x4 emulator needs a pty")

RIG = "bench-emulated.toml"  # NI AO on Dev1, the sensor's analog output on Dev2's AI
# 0.1 s of drive: longer than the write-ahead (0.05 s), so some blocks go to a running task
SEQUENCE = '[drive]\nn = 10\ndirection = "backward"\n[run]\ncycles = 50\nsettle_s = 0.002\n'
HOLD_V = 5.0  # the backward drive's rest at the DAQ: 100 V / 20 V/V
DAQMX_STATUS = -201003  # DevCannotBeAccessed, the emulator's default for kind "daqmx"


@dataclass(frozen=True)
class Case:
    rpc: str  # as named in nidaqmx_pb2
    phase: str  # which of its calls on the AO tasks: see `call_number`

    def __str__(self) -> str:
        return f"{self.rpc}-{self.phase}"


CASES = [
    Case("CreateTask", "drive"),
    Case("CfgSampClkTiming", "drive"),
    Case("WriteAnalogF64", "drive"),  # the first block, before the start
    Case("StartTask", "drive"),
    Case("WriteAnalogF64", "streaming"),  # the last block, into the running task
    Case("GetWriteAttributeUInt64", "streaming"),  # samples generated, while it runs
    Case("StopTask", "drive"),
    Case("GetWriteAttributeUInt64", "after-stop"),  # the count that tells the held level
    Case("ClearTask", "drive"),
    Case("CreateTask", "release"),
    Case("CfgSampClkTiming", "release"),
    Case("WriteAnalogF64", "release"),
    Case("StartTask", "release"),
    Case("WaitUntilTaskDone", "release"),
    Case("ClearTask", "release"),
]
KINDS = ["unavailable", "daqmx", "gone", "reply-lost"]


@dataclass
class Outcome:
    code: int
    last_line: str
    output: str
    dac_v: float
    release_v: np.ndarray  # the level before the release, then every sample it generated
    failed_calls: int  # calls the fault made fail
    at_zero_on_file: bool | None
    levels_on_file: dict[str, tuple[float, float]]
    max_step_v: float  # the rig's safety.release_max_step_v


def run_once(tmp_path: Path, capsys: pytest.CaptureFixture[str], faults: str = "") -> Outcome:
    rig = tmp_path / RIG
    rig.write_text(f"{rig_text(RIG, tmp_path)}\n[faults]\n{faults}", encoding="utf-8")
    config = load_rig(rig)
    sequence = tmp_path / "seq.toml"
    sequence.write_text(SEQUENCE, encoding="utf-8")
    out = tmp_path / "run.h5"
    served = serve_rig(config, str(rig))
    try:
        code = main(["run", str(sequence), "--rig", str(rig), "--out", str(out)])
        server = served.server
        dac_v = server.dac_v("Dev1/ao0")
        finite = server.dac_finite_v("Dev1/ao0")
        recent = server.dac_recent_v("Dev1/ao0")
        log = server.log
    finally:
        served.close()
    captured = capsys.readouterr()
    output = captured.out + captured.err
    # the ramps are the finite tasks, after the drive: the level before is the drive's last
    before = recent[-finite.size - 1] if recent.size > finite.size else 0.0
    failed = sum(c.error_code in (INJECTED_UNAVAILABLE, DAQMX_STATUS) for c in log)
    at_zero, levels = None, {}
    if out.exists():
        with labrig.recording.open(out) as recording:
            record = recording.sessions[-1].record
            if record is not None:
                at_zero, levels = record.safe_state.at_zero, record.safe_state.levels_v
    lines = captured.out.strip().splitlines()
    return Outcome(
        code,
        lines[-1] if lines else "",
        output,
        dac_v,
        np.r_[before, finite],
        failed,
        at_zero,
        levels,
        config.safety.release_max_step_v,
    )


def call_number(log: list[Call], case: Case) -> int:
    """The number (1-based, among all calls of ``case.rpc``) of the call the phase names:
    on the drive's task its first ("drive"), its last between its start and its first stop
    ("streaming"), its last ("after-stop"); on the release's task its first."""
    tasks = [c.task for c in log if c.rpc == "CreateAOVoltageChan"]
    drive, release = tasks[0], tasks[-1]
    assert drive != release, "the census run made no release: nothing to fault"

    def first(rpc: str) -> int:
        return next(at for at, c in enumerate(log) if c.rpc == rpc and c.task == drive)

    task = release if case.phase == "release" else drive
    calls = [at for at, c in enumerate(log) if c.rpc == case.rpc]  # where each one is
    numbered = [(n, at) for n, at in enumerate(calls, start=1) if log[at].task == task]
    if case.phase == "streaming":
        running = [n for n, at in numbered if first("StartTask") < at < first("StopTask")]
        assert running, f"no {case.rpc} to the running drive in the census run"
        return running[-1]
    return numbered[-1][0] if case.phase == "after-stop" else numbered[0][0]


@pytest.fixture(scope="module")
def census(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[Case, int]]:
    """The fault-free run: which call of each RPC each case's fault must hit."""
    tmp_path = tmp_path_factory.mktemp("census")
    rig = tmp_path / RIG
    rig.write_text(rig_text(RIG, tmp_path), encoding="utf-8")
    sequence = tmp_path / "seq.toml"
    sequence.write_text(SEQUENCE, encoding="utf-8")
    served = serve_rig(load_rig(rig), str(rig))
    try:
        out = tmp_path / "run.h5"
        assert main(["run", str(sequence), "--rig", str(rig), "--out", str(out)]) == 0
        log = served.server.log
        assert Counter(c.error_code for c in log)[0] == len(log)  # no call failed
        yield {case: call_number(log, case) for case in CASES}
    finally:
        served.close()


def assert_release_steps_down(outcome: Outcome) -> None:
    steps = np.diff(outcome.release_v)
    assert np.all(np.abs(steps) <= outcome.max_step_v + 1e-12), "a release step over the limit"
    assert np.all(np.diff(np.abs(outcome.release_v)) <= 1e-12), "a release stepped up"


def test_the_fault_free_run_releases_from_the_hold_in_limited_steps(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outcome = run_once(tmp_path, capsys)
    assert outcome.code == 0 and outcome.dac_v == 0.0
    assert outcome.release_v[0] == HOLD_V and outcome.release_v.size > 2
    assert_release_steps_down(outcome)
    assert outcome.last_line.startswith("outputs at 0 V")


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("case", CASES, ids=str)
def test_a_fault_at_any_ao_rpc_ends_at_0_v_or_says_unknown(
    census: dict[Case, int],
    case: Case,
    kind: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    faults = (
        f'rpc_fault = "{case.rpc}"\nrpc_fault_call = {census[case]}\nrpc_fault_kind = "{kind}"\n'
    )
    outcome = run_once(tmp_path, capsys, faults)
    assert outcome.failed_calls >= 1, "the fault never hit"
    assert_release_steps_down(outcome)
    says_zero = outcome.last_line.startswith("outputs at 0 V")
    says_unknown = "output level UNKNOWN" in outcome.last_line
    # a level confirmed before the link went (the release could not start): held, and said
    says_held = outcome.last_line.startswith(f"outputs NOT at 0 V (holding {outcome.dac_v:g} V)")
    if kind != "gone":  # one lost call or reply, one DAQmx error: a retry passes it
        assert outcome.dac_v == 0.0, outcome.output
        assert says_zero and "UNKNOWN" not in outcome.output, outcome.output
        assert outcome.code in (0, 1)
        assert outcome.at_zero_on_file is True
        return
    assert says_zero or says_unknown or says_held, outcome.output
    if says_zero:  # the link went before anything was output, or after the release
        assert outcome.dac_v == 0.0, f"said 0 V with the DAC at {outcome.dac_v} V"
        assert outcome.at_zero_on_file is True
    else:
        assert outcome.code not in (0, 1, 2), outcome.code  # "check the bench", not a run's
        assert outcome.at_zero_on_file is False
        low, high = outcome.levels_on_file["ao0"]
        assert low <= outcome.dac_v <= high  # what is on file holds what the DAC holds
