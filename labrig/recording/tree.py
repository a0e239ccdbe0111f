"""Nested mappings (a config, a parsed sequence file) as HDF5 groups of attributes, and back.

A number, string or boolean becomes an attribute; a list of them of one kind, an array
attribute; a mapping, a subgroup. Anything else (a list of tables, a mixed list) is stored as
its JSON text: the copy of the file kept as text stays the authority.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

NX_COLLECTION = "NXcollection"
_SCALARS = (bool, int, float, str)


def write_tree(group: h5py.Group, tree: Mapping[str, Any]) -> None:
    """Write ``tree`` into ``group``, made with ``track_order=True`` to keep the key order."""
    group.attrs["NX_class"] = NX_COLLECTION
    for key, value in tree.items():
        if value is None:  # TOML has no null: an unset key is simply absent
            continue
        if isinstance(value, Mapping) and "/" not in key and key not in (".", ""):
            write_tree(group.create_group(key, track_order=True), value)
        else:
            group.attrs[key] = _attribute(value)


def read_tree(group: h5py.Group) -> dict[str, Any]:
    tree: dict[str, Any] = {k: python_value(v) for k, v in group.attrs.items() if k != "NX_class"}
    for key, item in group.items():
        if isinstance(item, h5py.Group):
            tree[key] = read_tree(item)
    return tree


def python_value(value: Any) -> Any:
    """An attribute as h5py returns it, as the plain Python value that was written."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray):
        return [python_value(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _attribute(value: Any) -> Any:
    if isinstance(value, _SCALARS):
        return value
    if isinstance(value, list | tuple) and value:
        kinds = {type(v) for v in value}
        if len(kinds) == 1 and kinds <= set(_SCALARS):
            return list(value)
    return json.dumps(value, default=str)
