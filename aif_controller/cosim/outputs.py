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
import errno
import fcntl
import io
import math
import os
import secrets
import stat
import sys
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
TRACE_EXTRA_COLUMNS: tuple[str, ...] = ("ego_delta", "ego_lane", "other_gap", "conflict",
                                        "leader_id", "leader_gap")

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
    "min_distance_vehicle", "sumo_ego_collisions", "sumo_ego_collisions_unseen",
    "insertions_deferred", "arrived", "travel_time", "standing_unexplained_s",
    "red_lights_entered", "right_of_way_violations",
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
    rows, columns = _rows_and_columns(rows_or_df, columns)
    return write_atomic(Path(path), csv_bytes(rows, columns))


def _rows_and_columns(rows_or_df, columns) -> tuple[list, list[str]]:
    if hasattr(rows_or_df, "to_dict") and hasattr(rows_or_df, "columns"):
        frame = rows_or_df
        columns = list(columns) if columns is not None else [str(c) for c in frame.columns]
        return frame.to_dict(orient="records"), columns
    rows = list(rows_or_df)
    return rows, list(columns) if columns is not None else column_order(rows, ())


def csv_bytes(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> bytes:
    """The CSV text (UTF-8) of ``rows`` under the header ``columns``, every value
    :func:`format_value`'s text of it."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([format_value(row.get(c)) for c in columns])
    return buffer.getvalue().encode("utf-8")


#: ``--format``: the file type of a run's trace and summary (``docs/outputs.md``, Parquet)
TABLE_FORMATS: tuple[str, ...] = ("csv", "parquet")


def check_format(fmt: str, option: str = "--format") -> str:
    """``fmt`` if it is one of :data:`TABLE_FORMATS`, else a UserError naming ``option``."""
    if fmt not in TABLE_FORMATS:
        raise UserError(f"{option} {fmt}: choose one of {', '.join(TABLE_FORMATS)}")
    return fmt


def table_name(stem: str, fmt: str) -> str:
    """The file name of the table ``stem`` (``trace``, ``summary``) in the format ``fmt``."""
    return f"{stem}.{check_format(fmt)}"


def write_table_atomic(path, rows_or_df, columns: Sequence[str] | None = None,
                       fmt: str = "csv") -> Path:
    """Write a table as :func:`write_csv_atomic` does, as CSV or as Parquet (``fmt``); ``path``
    has no suffix, the format's is added (``trace`` -> ``trace.parquet``). Returns the path
    written."""
    path = Path(path)
    path = path.parent / table_name(path.name, fmt)
    rows, columns = _rows_and_columns(rows_or_df, columns)
    data = csv_bytes(rows, columns) if fmt == "csv" else parquet_bytes(rows, columns)
    return write_atomic(path, data)


def _cell(value: Any) -> tuple[str, Any]:
    """``(kind, value)`` of one table value: kind ``null`` (an empty CSV field), ``bool``,
    ``int``, ``float`` (rounded as the CSV writes it) or ``str`` (the CSV text)."""
    text = format_value(value)
    if text == "":
        return "null", None
    if isinstance(value, (bool, np.bool_)):
        return "bool", bool(value)
    if isinstance(value, (int, np.integer)):
        return "int", int(value)
    if isinstance(value, (float, np.floating)):
        return "float", float(text)
    return "str", text


def parquet_bytes(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> bytes:
    """The Parquet file of ``rows`` under ``columns``: the CSV's values, typed.

    A column's type is the narrowest of its values': bool, int64, float64, else string (the CSV
    text); an empty CSV field (None, NaN, '') is a null; a column without any value is float64
    (as pandas reads an empty CSV column). Floats are rounded as the CSV writes them
    (:data:`FLOAT_FORMAT`), so that :func:`table_csv_bytes` gives back the CSV's bytes. No
    timestamp is written: the same rows give the same bytes with the same pyarrow.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = []
    for column in columns:
        cells = [_cell(row.get(column)) for row in rows]
        kinds = {kind for kind, _ in cells} - {"null"}
        if not kinds or kinds <= {"bool", "int", "float"} and "float" in kinds:
            arrays.append(pa.array([None if v is None else float(v) for _, v in cells], pa.float64()))
        elif kinds == {"bool"}:
            arrays.append(pa.array([v for _, v in cells], pa.bool_()))
        elif kinds <= {"bool", "int"}:
            arrays.append(pa.array([None if v is None else int(v) for _, v in cells], pa.int64()))
        else:
            arrays.append(pa.array([None if k == "null" else format_value(v) for k, v in cells],
                                   pa.string()))
    table = pa.Table.from_arrays(arrays, names=[str(c) for c in columns])
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def table_csv_bytes(path, data: bytes | None = None) -> bytes:
    """The CSV text of the table file ``path`` (``.csv`` or ``.parquet``; its bytes ``data`` if
    the caller has read them): the one way a result table is read, whichever its format. A
    Parquet file gives the bytes the CSV of the same rows holds. OSError if it cannot be read,
    ValueError naming the path if it is not a whole Parquet file."""
    path = Path(path)
    data = path.read_bytes() if data is None else data
    if path.suffix != ".parquet":
        return data
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(pa.BufferReader(data))
    except (pa.ArrowException, OSError) as exc:
        raise ValueError(f"{path}: not a readable Parquet file ({type(exc).__name__})") from None
    return csv_bytes(table.to_pylist(), table.column_names)


#: ``--sumo-output``: the SUMO outputs a run may ask for -> the file in the run directory
#: (``docs/outputs.md``, SUMO's own outputs; the options are ``sumo.SUMO_OUTPUT_OPTIONS``)
SUMO_OUTPUTS: dict[str, str] = {
    "fcd": "sumo-fcd.xml",
    "ssm": "sumo-ssm.xml",
    "tripinfo": "sumo-tripinfo.xml",
}


def parse_sumo_outputs(text: str | Sequence[str] | None, option: str = "--sumo-output"
                       ) -> tuple[str, ...]:
    """The SUMO outputs of a comma list such as ``fcd,ssm`` (or of a sequence of names), in the
    order of :data:`SUMO_OUTPUTS`, each once; a UserError naming ``option`` and the valid names
    for an unknown or empty name."""
    if text is None:
        return ()
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    valid = ", ".join(SUMO_OUTPUTS)
    for name in names:
        if name not in SUMO_OUTPUTS:
            what = f"unknown output {name!r}" if name else "an empty name"
            raise UserError(f"{option} {text if isinstance(text, str) else ','.join(names)}: "
                            f"{what}; give a comma list of {valid}")
    return tuple(n for n in SUMO_OUTPUTS if n in names)


def temporary_path(path) -> Path:
    """Where a file bound for ``path`` is written until it is whole: ``.<name>.<random>.tmp``
    in the same directory (what a batch removes when a killed run left it)."""
    path = Path(path)
    return path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"


def publish(tmp, path) -> Path:
    """Flush the finished file ``tmp`` (another program wrote it, by its path) to disk and rename
    it over ``path`` in the same directory, atomically; returns ``path``. Neither is followed if
    a symbolic link; a failure is an :class:`OutputError` naming ``path``, and ``tmp`` is then
    removed."""
    tmp, path = Path(tmp), Path(path)
    dir_fd = open_directory(path.parent)
    try:
        refuse_link(path, dir_fd)
        fd = os.open(tmp.name, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC, dir_fd=dir_fd)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp.name, path.name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp.name, dir_fd=dir_fd)
        raise output_error(path, exc) from None
    finally:
        os.close(dir_fd)
    return path


def write_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that a reader never sees a partial file; returns ``path``.

    The bytes go to a temporary file ``.<name>.<random>.tmp`` in the same directory (created if
    needed), are flushed to disk, and the file replaces ``path`` (``os.replace`` is atomic on one
    file system). The result gets the permissions of any new file (``0666`` less the umask). The
    only place in the package that writes a result.

    Symbolic links are never followed (``docs/outputs.md``, "Symbolic links"): the directory is
    opened with ``O_DIRECTORY | O_NOFOLLOW`` and the file created in it with ``O_EXCL |
    O_NOFOLLOW``, so a link in place of ``path`` or of its directory is an :class:`OutputError`
    naming it, and nothing is written through it. Any other failure of the file system (a full
    disk, a name too long, no permission, a read-only file system) is an :class:`OutputError` too,
    and ``path`` keeps what it held.
    """
    path = Path(path)
    parent = path.parent
    dir_fd = open_directory(parent)
    tmp = temporary_path(path).name
    created = False
    try:
        refuse_link(path, dir_fd)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o666, dir_fd=dir_fd)
        created = True
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path.name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
        created = False
    except OSError as exc:
        raise output_error(path, exc) from None
    finally:
        if created:
            with contextlib.suppress(OSError):
                os.unlink(tmp, dir_fd=dir_fd)
        os.close(dir_fd)
    return path


@contextlib.contextmanager
def open_for_writing(path, mode: str = "wb"):
    """A file object writing ``path`` in place (not atomically): for a file another program goes
    on writing by its path, such as ``sumo.log``. Created or truncated with ``O_NOFOLLOW``: a
    symbolic link in place of ``path`` or of its directory is an :class:`OutputError`, as in
    :func:`write_atomic`, and so is any other failure of the file system."""
    path = Path(path)
    dir_fd = open_directory(path.parent)
    try:
        refuse_link(path, dir_fd)
        fd = os.open(path.name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o666, dir_fd=dir_fd)
    except OSError as exc:
        raise output_error(path, exc) from None
    finally:
        os.close(dir_fd)
    with os.fdopen(fd, mode) as fh:
        yield fh


class OutputError(UserError):
    """A result file or directory that cannot be written: a symbolic link in its place, a full
    disk, a name too long, no permission, a read-only file system. Exit code 2; the message names
    the path and the reason in one line."""


#: errno -> what the one-line error says (``README``, Exit codes)
OUTPUT_ERRNOS = {
    errno.ENOSPC: "no space left on the device; free some space and run the command again "
                  "(finished runs are kept)",
    errno.EDQUOT: "the disk quota is exceeded; free some space and run the command again "
                  "(finished runs are kept)",
    errno.ENAMETOOLONG: "the file name is too long for the file system; choose a shorter --out "
                        "path or shorter names",
    errno.EACCES: "permission denied; choose a directory you can write",
    errno.EPERM: "operation not permitted; choose a directory you can write",
    errno.EROFS: "the file system is read-only; choose a writable --out",
    errno.ELOOP: "a symbolic link, which aif-sumo never follows inside its output directory; "
                 "remove the link, or use another --out directory",
    errno.ENOTDIR: "a file stands where a directory is needed; remove it, or use another --out "
                   "directory",
}


def output_error(path, exc: OSError) -> OutputError:
    """The :class:`OutputError` of ``exc``, an OSError met writing ``path``."""
    if isinstance(exc, OutputError):
        return exc
    why = OUTPUT_ERRNOS.get(exc.errno, exc.strerror or type(exc).__name__)
    return OutputError(f"{path}: cannot write it: {why}")


def open_directory(path) -> int:
    """A descriptor of the directory ``path`` (created with its parents if needed), opened with
    ``O_DIRECTORY | O_NOFOLLOW``: an :class:`OutputError` if it is a symbolic link or cannot be
    created or opened."""
    path = Path(path)
    try:
        if not os.path.lexists(path):
            path.mkdir(parents=True, exist_ok=True)
        return os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as exc:
        if os.path.islink(path):
            exc = OSError(errno.ELOOP, "a symbolic link")
        raise output_error(path, exc) from None


def refuse_link(path, dir_fd: int | None = None) -> None:
    """:class:`OutputError` if ``path`` is a symbolic link (its name looked up in ``dir_fd`` if
    given)."""
    path = Path(path)
    try:
        st = os.lstat(path.name if dir_fd is not None else path, dir_fd=dir_fd)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise output_error(path, OSError(errno.ELOOP, "a symbolic link"))


def check_tree(root, paths) -> None:
    """:class:`OutputError` naming the first symbolic link at or above any of ``paths`` below the
    output directory ``root`` (``root`` itself may be a link: it is the user's own path). Called
    before anything in the tree is rewritten."""
    root = Path(root)
    checked: set[Path] = set()
    for path in paths:
        path = Path(path)
        try:
            parts = path.relative_to(root).parts
        except ValueError:
            continue
        for k in range(1, len(parts) + 1):
            sub = root.joinpath(*parts[:k])
            if sub in checked:
                continue
            checked.add(sub)
            refuse_link(sub)
            if not sub.is_dir():
                break


LOCK_FILE = ".aif-sumo.lock"
#: the marker of what wrote an output directory: ``batch``, ``sweep`` or ``reproduction``
KIND_FILE = ".aif-sumo.kind"
KINDS = ("batch", "sweep", "reproduction")


def claim_kind(out, kind: str) -> None:
    """Record in ``out/.aif-sumo.kind`` that ``out`` holds a ``kind`` (one of :data:`KINDS`), or
    raise a UserError if it already holds another kind: a command never rewrites the aggregates
    of another kind of directory. A directory with results but no marker is taken as a batch
    or a sweep or reproduction by what its ``batch.json`` records (what wrote one before there
    were markers)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    out = Path(out)
    path = out / KIND_FILE
    refuse_link(path)
    found = None
    if path.is_file():
        try:
            found = path.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError):
            found = "?"
    elif (out / "batch.json").is_file():  # written before there were markers
        import json

        try:
            state = json.loads((out / "batch.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            state = {}
        state = state if isinstance(state, dict) else {}
        found = "sweep" if "sweep" in state else "reproduction" if "paper" in state else "batch"
    if found is not None and found != kind:
        command = {"batch": "batch", "sweep": "sweep", "reproduction": "reproduce"}.get(found)
        again = f"`aif-sumo {command}`" if command else "the command that wrote it"
        raise UserError(f"{out}: holds a {found}, not a {kind}: writing a {kind} there would replace "
                        f"its results; resume it with {again}, or use another --out directory")
    if found != kind or not path.is_file():
        write_atomic(path, f"{kind}\n".encode())


def check_kind(path, file: bool, writer: str, fix: str) -> None:
    """UserError if ``path`` exists but is not a file (``file``) or not a directory, or is a
    symbolic link: ``writer`` (e.g. "the run") could neither replace nor remove it without
    following the link. ``fix`` says what to do."""
    path = Path(path)
    if not os.path.lexists(path):
        return
    if path.is_symlink():
        raise OutputError(f"{path}: is a symbolic link, where {writer} writes a "
                          f"{'file' if file else 'directory'}; aif-sumo never follows a link inside "
                          f"its output directory: {fix}")
    if path.is_file() if file else path.is_dir():
        return
    found = ("a directory" if path.is_dir() else "a file" if path.is_file()
             else "a broken link or a special file")
    raise UserError(f"{path}: is {found}, where {writer} writes a {'file' if file else 'directory'}"
                    f"; {fix}")


def check_encodable(path, option: str) -> None:
    """UserError naming ``option`` if ``path`` cannot be handed to SUMO: libsumo takes UTF-8, and
    a name the locale could not decode (a C locale without UTF-8 mode) holds surrogates."""
    text = str(path)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise UserError(f"{option} {text.encode('utf-8', 'surrogateescape').decode('utf-8', 'replace')}: "
                        f"the path is not valid text in this locale ({sys.getfilesystemencoding()}); "
                        f"run with a UTF-8 locale (LC_ALL=C.UTF-8) or PYTHONUTF8=1") from None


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
        why = OUTPUT_ERRNOS.get(exc.errno, exc.strerror or str(exc))
        raise UserError(f"{option} {text}: cannot create the output directory "
                        f"({why})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{option} {text}: the output directory is not writable; choose another")
    return path


@contextlib.contextmanager
def claim_directory(path, option: str = "--out"):
    """Create the output directory ``path`` and hold it exclusively while the block runs.

    A second run into the same directory fails at once with a UserError (exit 2) instead of mixing
    its files with the first one's: the lock is an ``flock`` on ``path/.aif-sumo.lock``, released
    when the block ends or the process dies. An empty path, a path that exists as a file, lies
    under a file or cannot be created or written is a UserError naming ``option`` and the path; so
    is a symbolic link in place of the lock file (opened with ``O_NOFOLLOW``, never created
    through a link).
    """
    text = str(path)
    path = make_directory(path, option)
    lock = path / LOCK_FILE
    try:
        refuse_link(lock)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        raise output_error(lock, exc) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"{option} {text}: another aif-sumo run is writing into this directory; "
                            f"wait for it to end or choose another directory") from None
        yield path
    finally:
        os.close(fd)


def run_id(scenario: str, variant: str, seed: int) -> str:
    """The id of a run, e.g. ``lateral_incursion/noncompliant/seed0``."""
    return f"{scenario}/{variant}/seed{int(seed)}"


def trace_row(identity: dict, step: int, t: float, ego, others, truth, steer_rate: float,
              columns: dict, collision: bool, delta_known: bool,
              leader: tuple[str, float] | None = None) -> dict:
    """One trace row (column -> value) of a planning step, or of the collision instant.

    ``identity``: run_id, scenario, variant, seed; ``ego``, ``others``: true states
    (:class:`~.interface.VehicleView`); ``truth``: their :class:`~.metrics.Truth`; ``columns``: the
    controller's own columns (its choice of ``other_id`` among them; the runner's columns cannot be
    overwritten); ``delta_known``: the ego's steering angle is the runner's (else left empty);
    ``leader``: SUMO's leader of the ego and its bumper-to-bumper gap (m,
    :meth:`~.sumo.SumoAdapter.leader`), None where it has none (both columns empty).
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
    row["leader_id"], row["leader_gap"] = leader if leader is not None else (None, None)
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
    arrived = tally.end_reason == "ego_arrived"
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
        "min_distance_vehicle": tally.min_distance_vehicle,
        "sumo_ego_collisions": len(tally.sumo_ego_collisions),
        "sumo_ego_collisions_unseen": tally.unseen(),
        "insertions_deferred": tally.insertions_deferred,
        "arrived": arrived,
        "travel_time": tally.end_time - tally.depart_time if arrived else None,
        "standing_unexplained_s": tally.standing_unexplained,
        "red_lights_entered": tally.red_lights_entered,
        "right_of_way_violations": tally.right_of_way_violations,
    }
