"""The output layer of a run: trace and summary columns, rows, and atomic, byte-reproducible writing.

``TRACE_COLUMNS`` and ``SUMMARY_COLUMNS`` are the columns of the README's "The CSV files" in that
order; a file may carry further columns after them. A value that a run does not produce (a planner column of a
controller without a planner, the other vehicle when there is none) is written as an empty field,
never as a made-up number.

Values are formatted by :func:`format_value` so that the same run gives the same bytes: floats with
``%.10g`` (ten significant digits: micrometres on a net of kilometres), NaN and None as empty,
booleans as ``1`` / ``0``.
"""
from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError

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

# trace columns the runner owns; a controller's Decision.columns cannot overwrite them
RUNNER_COLUMNS = frozenset(
    ("run_id", "scenario", "variant", "seed", "step", "time", "ego_x", "ego_y", "ego_heading",
     "ego_speed", "ego_accel", "ego_steer_rate", "other_x", "other_y", "other_heading",
     "other_speed", "collision") + TRACE_EXTRA_COLUMNS)

SUMMARY_COLUMNS: tuple[str, ...] = (
    "run_id", "scenario", "variant", "seed", "outcome", "collision_time", "first_replan_time",
    "n_replans", "min_distance", "min_valence", "max_arousal", "wall_seconds",
)

#: a finished run's summary ``outcome`` (:func:`summary_row`; the runner's module docstring),
#: from the worst
OUTCOMES: tuple[str, ...] = ("collision", "avoided", "no_conflict")
#: the ``outcome`` a batch records for a run that failed and has no summary of its own
FAILED = "error"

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
    "emotion_angle", "emotion", "n_perceived", "v_des", "rule",
    "link_state"))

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
    replaces ``path`` (:func:`write_atomic`). Returns ``path``.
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
    return write_atomic(path, buffer.getvalue().encode("utf-8"))


def write_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that a reader never sees a partial file; returns ``path``.

    The bytes go to a temporary file ``.<name>.<random>.tmp`` in the same directory (created if
    needed), are flushed to disk, and the file replaces ``path`` (``os.replace`` is atomic on one
    file system). The result gets the permissions of any new file (``0666`` less the umask), not
    the private ``0600`` of a temporary file. The only place in the package that writes a result.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


LOCK_FILE = ".aif-sumo.lock"


def check_kind(path, file: bool, writer: str, fix: str) -> None:
    """UserError if ``path`` exists but is not a file (``file``) or not a directory: ``writer``
    (e.g. "the run") could neither replace nor remove it. ``fix`` says what to do."""
    path = Path(path)
    if not os.path.lexists(path) or (path.is_file() if file else path.is_dir()):
        return
    found = ("a directory" if path.is_dir() else "a file" if path.is_file()
             else "a broken link or a special file")
    raise UserError(f"{path}: is {found}, where {writer} writes a {'file' if file else 'directory'}"
                    f"; {fix}")


def make_directory(path, option: str = "--out") -> Path:
    """Create the output directory ``path`` (and its parents); a UserError naming ``option`` if
    the path is empty, exists as a file, lies under a file or cannot be created or written."""
    text = str(path)
    if not text.strip():
        raise UserError(f"{option} '': an empty path; name the output directory")
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{option} {text}: cannot create the output directory "
                        f"({exc.strerror or exc}); choose a writable directory") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{option} {text}: the output directory is not writable; choose another")
    return path


@contextlib.contextmanager
def claim_directory(path, option: str = "--out"):
    """Create the output directory ``path`` and hold it exclusively while the block runs.

    A second run into the same directory fails at once with a UserError (exit 2) instead of mixing
    its files with the first one's: the lock is an ``flock`` on ``path/.aif-sumo.lock``, released
    when the block ends or the process dies. An empty path, a path that exists as a file, lies
    under a file or cannot be created or written is a UserError naming ``option`` and the path.
    """
    text = str(path)
    path = make_directory(path, option)
    try:
        fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
    except OSError as exc:
        raise UserError(f"{option} {text}: cannot create or write the output directory "
                        f"({exc.strerror or exc}); choose a writable directory") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"{option} {text}: another aif-sumo run is writing into this directory; "
                            f"wait for it to end or choose another directory") from None
        yield path
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def run_id(scenario: str, variant: str, seed: int) -> str:
    """The id of a run, e.g. ``lateral_incursion/noncompliant/seed0``."""
    return f"{scenario}/{variant}/seed{int(seed)}"


def trace_row(identity: dict, step: int, t: float, ego, others, truth, steer_rate: float,
              columns: dict, collision: bool, delta_known: bool) -> dict:
    """One trace row (column -> value) of a planning step, or of the collision instant.

    ``identity``: run_id, scenario, variant, seed; ``ego``, ``others``: true states
    (:class:`~.interface.VehicleView`); ``truth``: their :class:`~.metrics.Truth`; ``columns``: the
    controller's own columns (its choice of ``other_id`` among them; the runner's columns cannot be
    overwritten); ``delta_known``: the ego's steering angle is the runner's (else left empty).
    """
    row: dict = {
        **identity, "step": step, "time": t,
        "ego_x": ego.state[0], "ego_y": ego.state[1], "ego_heading": ego.state[2],
        "ego_speed": ego.state[3], "ego_accel": ego.accel, "ego_steer_rate": steer_rate,
    }
    chosen = None
    wanted = columns.get("other_id")
    if wanted not in (None, ""):
        chosen = next((i for i, o in enumerate(others) if o.id == wanted), None)
    elif others:
        chosen = int(np.argmin(truth.gaps))
    if chosen is not None:
        o = others[chosen]
        row.update({"other_id": o.id, "other_x": o.state[0], "other_y": o.state[1],
                    "other_heading": o.state[2], "other_speed": o.state[3]})
    elif wanted not in (None, ""):
        row["other_id"] = wanted
    for key, value in columns.items():
        if key not in RUNNER_COLUMNS and key != "other_id":
            row[key] = value
    row["collision"] = collision
    row["ego_delta"] = ego.state[4] if delta_known else None
    row["ego_lane"] = ego.lane_id
    row["other_gap"] = float(truth.gaps[chosen]) if chosen is not None else None
    row["conflict"] = bool(truth.conflicts.any())
    return row


def summary_row(identity: dict, rows: Sequence[Mapping[str, Any]], tally, controller: str,
                ego_id: str, wall_seconds: float) -> dict:
    """The one summary row of a run from its trace ``rows`` and its :class:`~.metrics.Tally`."""
    coll = tally.collision
    if coll is not None:
        outcome = "collision"
    elif tally.first_conflict_time is not None:
        outcome = "avoided"
    else:
        outcome = "no_conflict"

    def values(column):
        out = []
        for r in rows:
            v = r.get(column)
            if v is None or (isinstance(v, float) and math.isnan(v)) or v == "":
                continue
            out.append((r["time"], v))
        return out

    replans = values("replanned")
    fired = [t for t, v in replans if bool(v) and str(v).lower() not in ("0", "false")]
    valence = [float(v) for _, v in values("valence")]
    arousal = [float(v) for _, v in values("arousal")]
    sumo_coll = "; ".join(f"t={c['time']:.2f} {c['collider']}->{c['victim']} ({c['type']})"
                          for c in tally.sumo_collisions[:5])
    if len(tally.sumo_collisions) > 5:
        sumo_coll += f"; ... {len(tally.sumo_collisions)} records in all"
    return {
        **identity, "outcome": outcome,
        "collision_time": coll["time"] if coll else None,
        "first_replan_time": (fired[0] if fired else None) if replans else None,
        "n_replans": len(fired) if replans else None,
        "min_distance": tally.min_distance if math.isfinite(tally.min_distance) else None,
        "min_valence": min(valence) if valence else None,
        "max_arousal": max(arousal) if arousal else None,
        "wall_seconds": wall_seconds,
        "controller": controller, "ego_id": ego_id,
        "end_reason": tally.end_reason, "end_time": tally.end_time, "n_steps": len(rows),
        "collision_with": coll["with"] if coll else None,
        "collision_speed": coll["speed"] if coll else None,
        "collision_x": coll["x"] if coll else None, "collision_y": coll["y"] if coll else None,
        "first_conflict_time": tally.first_conflict_time,
        "sumo_collisions": sumo_coll,
    }
