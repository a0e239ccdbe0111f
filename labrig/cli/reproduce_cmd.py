"""`labrig reproduce`: the paper's simulated figures as PNG + HDF5, and the six findings."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivers.errors import ConfigError

if TYPE_CHECKING:
    from labrig.reproduce import Reproduction


def register(sub: Any) -> None:
    p = sub.add_parser(
        "reproduce",
        help="regenerate the paper's simulated figures and check its six findings",
        description="Simulate Figs. 5, 7, 8 and 10 of Zhang et al. (2018) on the default "
        "physics preset; write one PNG per figure and reproduce.h5 with the data; print "
        "whether each finding of docs/physics.md holds. Exit code 1 if one does not.",
    )
    p.add_argument("--out", type=Path, default=Path("out/reproduce"), help="output folder")
    p.set_defaults(run=run_reproduce)


def run_reproduce(args: argparse.Namespace) -> int:
    from labrig.gui.figures import render_png
    from labrig.reproduce import reproduce

    out: Path = args.out
    data_path = out / "reproduce.h5"
    if data_path.exists():
        raise ConfigError(f"{data_path} exists; choose another --out or remove it")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create it ({exc.strerror})") from None
    result = reproduce()
    for figure in result.figures:
        render_png(figure, out / f"{figure.name}.png")
    write_data(result, data_path)
    print(
        f"figures and data in {out}/: "
        + ", ".join(f"{f.name}.png" for f in result.figures)
        + ", reproduce.h5\n"
    )
    print(f"{'#':>2}  {'':4}  finding / measured")
    for finding in result.findings:
        verdict = "pass" if finding.passed else "FAIL"
        print(f"{finding.number:>2}  {verdict:4}  {finding.claim}\n{'':8}{finding.measured}")
    return 0 if all(f.passed for f in result.findings) else 1


def write_data(result: Reproduction, path: Path) -> None:
    """One group per figure, one per panel, x/y datasets per curve, units on each."""
    import h5py

    with h5py.File(path, "w-") as f:
        f.attrs["title"] = "labrig reproduce: Zhang et al. 2018, simulated figures"
        for figure in result.figures:
            g = f.create_group(figure.name)
            g.attrs["title"] = figure.title
            for i, panel in enumerate(figure.panels):
                pg = g.create_group(f"panel{i}")
                pg.attrs["title"] = panel.title
                for k, curve in enumerate(panel.curves):
                    cg = pg.create_group(f"curve{k}")
                    cg.attrs["label"] = curve.label
                    for name, values, units, label in (
                        ("x", curve.x, figure.x_units, figure.x_label),
                        ("y", curve.y, figure.y_units, figure.y_label),
                    ):
                        ds = cg.create_dataset(name, data=values)
                        ds.attrs["units"], ds.attrs["long_name"] = units, label
        findings = f.create_group("findings")
        for finding in result.findings:
            fg = findings.create_group(str(finding.number))
            fg.attrs["claim"], fg.attrs["measured"] = finding.claim, finding.measured
            fg.attrs["passed"] = finding.passed
