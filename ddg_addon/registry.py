"""Which DDG simulations exist: each solver feature registers a :class:`BakeEntry`.

The CLI's ``--bake-all`` and the sidebar's "Bake All" walk this registry, so a
new solver becomes bakeable headless by adding one entry in its module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

__all__ = ["BakeEntry", "register_bake", "bake_entries"]


@dataclass(frozen=True)
class BakeEntry:
    name: str  # short id, e.g. "curvature_flow"
    label: str  # for reports
    operator: str  # bpy.ops idname, e.g. "object.ddg_curvature_flow_bake"
    is_enabled: Callable  # (obj) -> bool: does this object carry an enabled simulation of this kind?


_entries: dict[str, BakeEntry] = {}


def register_bake(entry: BakeEntry) -> None:
    _entries[entry.name] = entry


def unregister_bake(name: str) -> None:
    _entries.pop(name, None)


def bake_entries() -> list[BakeEntry]:
    return list(_entries.values())
