"""Where SUMO's programs are: the ``eclipse-sumo`` wheel's ``SUMO_HOME``, else ``PATH``."""
from __future__ import annotations

import shutil
from pathlib import Path


def sumo_binary(name: str) -> str | None:
    """Path of one of SUMO's programs (``sumo``, ``sumo-gui``, ``netconvert``, ...): the
    ``eclipse-sumo`` wheel's, else the one on PATH, else None."""
    try:
        import sumo
    except ImportError:
        sumo = None
    if sumo is not None:
        candidate = Path(sumo.SUMO_HOME) / "bin" / name
        if candidate.is_file():
            return str(candidate)
    return shutil.which(name)
