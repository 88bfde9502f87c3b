"""The CSV contract of a run: trace and summary columns, and atomic, byte-reproducible writing.

``TRACE_COLUMNS`` and ``SUMMARY_COLUMNS`` are the columns of SPEC section 6 in that order; a file
may carry further columns after them. A value that a run does not produce (a planner column of a
controller without a planner, the other vehicle when there is none) is written as an empty field,
never as a made-up number.

Values are formatted by :func:`format_value` so that the same run gives the same bytes: floats with
``%.10g`` (ten significant digits: micrometres on a net of kilometres), NaN and None as empty,
booleans as ``1`` / ``0``.
"""
from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

TRACE_COLUMNS: tuple[str, ...] = (
    "run_id", "scenario", "variant", "seed", "step", "time",
    "ego_x", "ego_y", "ego_heading", "ego_speed", "ego_accel", "ego_steer_rate",
    "other_id", "other_x", "other_y", "other_heading", "other_speed",
    "g_prag", "g_prag_collision", "g_epist", "efe", "surprise", "replanned", "belief_reset",
    "p_collision", "valence", "valence_actual", "valence_expected", "valence_onestep",
    "arousal", "arousal_norm", "arousal_kinematic", "emotion_x", "emotion_y", "emotion_angle",
    "emotion", "collision",
)

# Columns the runner adds after the contract columns of the trace.
TRACE_EXTRA_COLUMNS: tuple[str, ...] = ("ego_delta", "ego_lane", "other_gap", "conflict")

SUMMARY_COLUMNS: tuple[str, ...] = (
    "run_id", "scenario", "variant", "seed", "outcome", "collision_time", "first_replan_time",
    "n_replans", "min_distance", "min_valence", "max_arousal", "wall_seconds",
)

# Columns the runner adds after the contract columns of the summary.
SUMMARY_EXTRA_COLUMNS: tuple[str, ...] = (
    "controller", "ego_id", "end_reason", "end_time", "n_steps", "collision_with",
    "collision_speed", "collision_x", "collision_y", "first_conflict_time", "sumo_collisions",
)

# The driver model's quantities (aif_controller.model.driver.StepValues fields) -> trace columns,
# in the order they follow the contract columns.
DRIVER_COLUMNS: tuple[tuple[str, str], ...] = tuple((name, name) for name in (
    "g_prag", "g_prag_collision", "g_epist", "efe", "surprise", "surprise_increment", "replanned",
    "belief_reset", "p_collision", "valence", "valence_actual", "valence_expected",
    "valence_onestep", "arousal", "arousal_norm", "arousal_kinematic", "emotion_x", "emotion_y",
    "emotion_angle", "emotion", "n_perceived"))

FLOAT_FORMAT = "%.10g"


def driver_columns(values) -> dict[str, Any]:
    """Trace columns of one planning step's model quantities (a ``StepValues``)."""
    return {column: getattr(values, name) for name, column in DRIVER_COLUMNS}


def format_value(value: Any) -> str:
    """One CSV field: the fixed text form of ``value`` (see the module docstring)."""
    if value is None or type(value).__name__ in ("NAType", "NaTType"):
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isnan(value):
            return ""
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = FLOAT_FORMAT % value
        return "0" if text == "-0" else text
    return str(value)


def column_order(rows: Iterable[Mapping[str, Any]], base: Sequence[str]) -> list[str]:
    """``base`` followed by every other key of ``rows`` in order of first appearance."""
    columns = list(base)
    seen = set(columns)
    for row in rows:
        for key in row:
            if key not in seen:
                seen.add(key)
                columns.append(key)
    return columns


def write_csv_atomic(path, rows_or_df, columns: Sequence[str] | None = None) -> Path:
    """Write ``rows_or_df`` to ``path`` so that a reader never sees a partial file.

    ``rows_or_df``: a sequence of mappings (missing keys are empty fields) or a pandas DataFrame.
    ``columns``: the column order; by default the DataFrame's columns, or for rows the keys in
    order of first appearance. The text goes to a temporary file in the same directory, which then
    replaces ``path`` (``os.replace`` is atomic on one file system). Returns ``path``.
    """
    path = Path(path)
    if hasattr(rows_or_df, "to_dict") and hasattr(rows_or_df, "columns"):
        frame = rows_or_df
        columns = list(columns) if columns is not None else [str(c) for c in frame.columns]
        rows = frame.to_dict(orient="records")
    else:
        rows = list(rows_or_df)
        columns = list(columns) if columns is not None else column_order(rows, ())
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([format_value(row.get(c)) for c in columns])
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(buffer.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates the file private (0600): give the result the permissions of any new file
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path
