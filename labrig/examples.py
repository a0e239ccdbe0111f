"""The bundled examples: the rig configs, sequences and studies shipped with labrig, found by
name.

They are the checkout's configs/ folder, which the distribution installs as the package
`labrig.configs` (pyproject.toml maps it), so after a plain `pip install .` the loaders find
`labrig run demo`, `labrig study fig10-dense` and `labrig emulate --rig bench-emulated` from
any folder.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Literal

from drivers.errors import ConfigError

Kind = Literal["rig", "sequence", "study"]
_PACKAGES: dict[Kind, str] = {
    "rig": "labrig.configs",
    "sequence": "labrig.configs.sequences",
    "study": "labrig.configs.studies",
}


def bundled(kind: Kind) -> dict[str, Path]:
    """The bundled examples of ``kind`` by name (the file's stem): "demo", "bench-emulated"."""
    folder = resources.files(_PACKAGES[kind])
    return {
        entry.name.removesuffix(".toml"): Path(str(entry))
        for entry in folder.iterdir()
        if entry.name.endswith(".toml")
    }


def resolve(path: Path, kind: Kind) -> Path:
    """``path`` when anything is there or it names a folder; else the bundled example that a
    bare name ("demo") names; else a one-line `ConfigError` listing the bundled names."""
    if path.exists() or path.is_symlink() or path.parent != Path():
        return path  # the loader reads it, or says in one line why it cannot
    examples = bundled(kind)
    if path.name in examples:
        return examples[path.name]
    raise ConfigError(
        f"{path}: no such file, nor a bundled {kind}; bundled: {', '.join(sorted(examples))}"
    )
