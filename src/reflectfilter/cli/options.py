"""What several commands share: the scan suffixes their help names, and ``--pcd-data``."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.errors import ConfigError
from reflectfilter.io.columns import DataKind
from reflectfilter.io.formats import SCAN_SUFFIXES

__all__ = ["SUFFIXES", "ConfigOption", "PcdDataOption", "ProfileOption", "pcd_data_for"]

#: The scan file suffixes, as a help text names them: ".pcd, .ply, .las, .laz".
SUFFIXES = ", ".join(SCAN_SUFFIXES)

#: ``--config``: the YAML configuration (``reflectfilter config`` prints the defaults).
ConfigOption = Annotated[
    Path | None, typer.Option("--config", metavar="YAML", help="YAML configuration.")
]
#: ``--profile``: a sensor profile applied under the YAML.
ProfileOption = Annotated[
    str | None,
    typer.Option(
        "--profile", metavar="NAME", help="Sensor profile (see `reflectfilter profiles`)."
    ),
]

#: The DATA kinds of PCD v0.7.
_KINDS: tuple[DataKind, ...] = ("ascii", "binary", "binary_compressed")

#: ``--pcd-data``: None when not given, so that a command can tell a choice from the default;
#: checked by :func:`pcd_data_for`, whose error is one line in the style of the others.
PcdDataOption = Annotated[
    str | None,
    typer.Option(
        "--pcd-data",
        metavar="ascii|binary|binary_compressed",
        help="DATA kind of the PCD outputs (default: binary). Other formats keep their own "
        "encoding; an error if no output is a PCD file.",
    ),
]


def pcd_data_for(value: str | None, outputs: Iterable[Path]) -> DataKind:
    """The PCD DATA kind to write; a ``--pcd-data`` that no output would follow is refused
    (the user asked for something that would not happen), one that some follow is not (a
    folder of PCD and PLY scans: the PCD ones follow it)."""
    if value is None:
        return "binary"
    kind = next((k for k in _KINDS if k == value), None)
    if kind is None:
        raise ConfigError(f"--pcd-data: expected ascii, binary or binary_compressed, got '{value}'")
    names = list(outputs)
    if not any(p.suffix.lower() == ".pcd" for p in names):
        shown = ", ".join(str(p) for p in names[:3]) + (", ..." if len(names) > 3 else "")
        raise ConfigError(f"--pcd-data: no output is a PCD file ({shown})")
    return kind
