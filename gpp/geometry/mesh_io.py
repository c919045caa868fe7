"""Loading one mesh file for the geometry commands, with errors that name the file."""

from __future__ import annotations

import warnings
from pathlib import Path

from gpp.errors import GppError
from gpp.objects.model import ObjectModel
from gpp.objects.sets import MESH_SUFFIXES, load_mesh_file


def load_mesh_arg(path: Path | str) -> ObjectModel:
    """The --mesh argument as an ObjectModel; a missing, unsupported or unreadable file raises GppError."""
    path = Path(path)
    if not path.exists():
        raise GppError(f"mesh file {str(path)!r} does not exist")
    if not path.is_file():
        raise GppError(f"mesh path {str(path)!r} is not a file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise GppError(
            f"mesh file {str(path)!r} has an unsupported suffix; valid: {', '.join(MESH_SUFFIXES)}"
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obj = load_mesh_file(path)
    if obj is None:
        reason = str(caught[-1].message) if caught else "unreadable"
        raise GppError(f"cannot use mesh file {str(path)!r}: {reason}")
    return obj
