"""Seeded batches of runs, in parallel on this machine or on a dask.distributed cluster, resumable.

Over 800 lines because it is the runs layer of ``batch``, ``sweep`` and ``reproduce`` alike: the
planning of run specs and its bounds, the output directory's layout, kind and settings, the
verification of finished runs, the two executors and the aggregates share ``RunSpec`` and the
directory layout; the command tails of batch and sweep are still their own.

A batch is every scenario (``.sumocfg``) crossed with the seeds ``0 .. runs-1``. Each run writes to
its own directory ``OUT/runs/<scenario>/<variant>/seed<N>/`` (``<scenario>`` is the sumocfg's
directory name, ``<variant>`` its stem, as in the trace's ``scenario`` and ``variant`` columns):
``trace.csv``, ``summary.csv``, ``sumo.log`` and, with ``save_predictions``, ``predictions.npz``
(``trace.parquet`` and ``summary.parquet`` with ``fmt="parquet"``, and SUMO's outputs the runs
ask for: ``docs/outputs.md``, Parquet and SUMO's own outputs). Below, ``trace.csv`` and
``summary.csv`` stand for the run's files in either format (``RunSpec.trace_file``,
``RunSpec.summary_file``); the aggregates are CSV.

Finished, failed, resumed
    A run is *finished* when its files pass :func:`verify_run`: ``summary.csv`` with the summary
    columns and one row of that run, ``trace.csv`` with the trace columns and ``n_steps`` rows,
    and both with the SHA-256 checksums that :func:`record_completion` wrote to ``complete.json``
    when the run ended. The runner writes ``trace.csv`` first and ``summary.csv`` last, each
    atomically (temporary file + ``os.replace``), so an interrupted run is never finished; a run
    whose files were damaged afterwards (truncated, emptied, deleted, edited) fails the check and
    runs again. Re-running the same command skips the finished runs and runs the others. The
    batch directory is held exclusively (``claim_directory``) while a batch runs in it. A run that fails (bad input, SUMO failing, the process
    dying) writes its error message to ``error.txt`` in its directory and the batch goes on; it has
    no ``summary.csv``, so re-running the command retries it (after the input has been fixed). The
    batch's settings (controller, ego, overrides) are kept in ``OUT/batch.json``; resuming with
    other settings is refused, because the finished runs would no longer describe the command;
    so is a batch directory with a directory or a symbolic link in place of one of its files or
    directories (:func:`check_layout`), or one that holds another kind of output (a sweep's, a
    reproduction's: ``.aif-sumo.kind``), before anything in it is rewritten. ``predictions.npz``
    is checksummed in ``complete.json`` like the trace and the summary. At most ``MAX_RUNS`` runs
    per scenario and ``MAX_PLANNED_RUNS`` in all (``README``, Bounds).

Aggregates
    ``OUT/summary.csv``: one row per run of the batch, finished or failed, in the order scenario
    (as given), seed; the run's own summary row, and for a failed run a row with ``outcome =
    error`` and the message in the ``error`` column (empty for the others). Rewritten after every
    run that ends. ``OUT/traces.csv``: the trace rows of every finished run, same order; written
    at the end of the batch and when it is interrupted (Ctrl-C). Both are atomic writes. Values are
    copied as text, so the aggregates hold exactly the bytes of the per-run files.

Process isolation (libsumo holds one simulation per process)
    ``executor="local"``: at most ``jobs`` run processes, started with the ``spawn`` method (a
    fresh interpreter); each runs one run at a time, calling
    :func:`~aif_controller.cosim.runner.run_scenario`, which writes straight into the run
    directory, and sends a short result back through a pipe, then takes the next run: libsumo
    starts a new simulation once the previous one is closed, and a run's files are the same bytes
    as from a fresh process (tested), so the start-up of the interpreter, numba's kernels and
    libsumo is paid once per process, not once per run. A process whose run failed is not
    reused. A process that dies without a result (SUMO crashing, a kill) is recorded as a failed
    run of exactly that run, and the batch goes on in a new process. On Ctrl-C or SIGTERM the
    runs in flight are terminated and waited for before the lock is released, and a run process
    dies with the batch process if that is killed (``docs/outputs.md``, Interruptions).

    ``executor="dask"``: a dask worker process runs many tasks, and its processes are daemonic, so
    they cannot use a process pool. Each task runs ``python -m aif_controller run ...`` as a
    subprocess into a temporary directory on the worker and returns the files' bytes; the client
    writes them into the run directory (summary last, atomically). The output directory therefore
    need not be shared with the workers, but the scenario files must be readable at the same paths
    on every worker and the workers need this package installed (or importable from the same
    checkout). The dask import happens only for this executor.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..cosim.outputs import (KIND_FILE, SUMO_OUTPUTS, OutputError, check_format, claim_directory,
                              claim_kind, make_directory, parse_sumo_outputs, run_id,
                              table_csv_bytes, table_name, write_atomic)
from ..errors import SimulationError, UserError
from ..options import (add_controller_option, add_ego_option, add_max_sim_time_option,
                       add_output_options, add_set_option, overrides_from_args)

RUNS_DIR = "runs"
ERROR_FILE = "error.txt"
PREDICTIONS = "predictions.npz"
COMPLETE_FILE = "complete.json"
STATE_FILE = "batch.json"
EXECUTORS = ("local", "dask")
#: runs per scenario of a batch (``--runs``), and runs of one batch, sweep or reproduction in all:
#: the planned runs are held in memory and each gets a directory, so a typo such as
#: ``--runs 1000000000`` is refused at once instead of planning for minutes (README, "Bounds")
MAX_RUNS = 10_000
MAX_PLANNED_RUNS = 100_000
#: the settings of a batch's outputs where ``batch.json`` has none (written before they existed)
OUTPUT_DEFAULTS = {"format": "csv", "sumo_output": []}


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch: what to run and where its files go. Picklable (sent to workers)."""

    sumocfg: str  # absolute path
    scenario: str
    variant: str
    seed: int
    run_dir: str  # absolute path
    controller: str
    ego: str | None
    overrides: tuple[tuple[str, str, str], ...]
    max_sim_time: float | None = None  # run --max-sim-time; None: the run's default
    fmt: str = "csv"  # run --format
    sumo_outputs: tuple[str, ...] = ()  # run --sumo-output

    @property
    def run_id(self) -> str:
        return run_id(self.scenario, self.variant, self.seed)

    @property
    def trace_file(self) -> str:
        return table_name("trace", self.fmt)

    @property
    def summary_file(self) -> str:
        return table_name("summary", self.fmt)

    @property
    def run_files(self) -> tuple[str, ...]:
        """The files of the run directory but its summary (which the dask path copies last)."""
        return ((self.trace_file, table_name("trace.incomplete", self.fmt), "sumo.log", PREDICTIONS)
                + tuple(SUMO_OUTPUTS[n] for n in self.sumo_outputs))


# ---------------------------------------------------------------------------------------- runs

def scenario_key(sumocfg: Path) -> tuple[str, str]:
    """``(scenario, variant)`` of a sumocfg: its directory name and stem, as the runner names them."""
    path = Path(sumocfg).resolve()
    return path.parent.name, path.stem


def plan_runs(scenarios: Sequence, runs: int, out: Path, controller: str, ego: str | None,
              overrides: Sequence[tuple[str, str, str]],
              max_sim_time: float | None = None, fmt: str = "csv",
              sumo_outputs: Sequence[str] = ()) -> list[RunSpec]:
    """Every run of the batch, in order scenario (as given), seed; ``fmt``, ``sumo_outputs``:
    the files each run writes (``run --format``, ``--sumo-output``)."""
    check_runs(runs, "scenario")
    check_format(fmt)
    sumo_outputs = parse_sumo_outputs(sumo_outputs)
    if not scenarios:
        raise UserError("batch: name at least one SCENARIO.sumocfg")
    check_planned(len(scenarios) * runs, f"{len(scenarios)} scenarios x --runs {runs}")
    seen: dict[tuple[str, str], Path] = {}
    specs = []
    for cfg in scenarios:
        cfg = Path(cfg).resolve()
        key = scenario_key(cfg)
        if key in seen:
            if seen[key] == cfg:
                continue  # named twice: run it once
            raise UserError(f"{cfg}: same scenario/variant name '{key[0]}/{key[1]}' as {seen[key]}; "
                            f"runs are stored by directory name and file stem, so rename one")
        seen[key] = cfg
        for seed in range(runs):
            run_dir = Path(out).resolve() / RUNS_DIR / key[0] / key[1] / f"seed{seed}"
            specs.append(RunSpec(str(cfg), key[0], key[1], seed, str(run_dir), controller, ego,
                                 tuple(tuple(o) for o in overrides), max_sim_time, fmt,
                                 sumo_outputs))
    return specs


def check_runs(runs: int, per: str) -> None:
    """UserError naming ``--runs`` unless ``1 <= runs <= MAX_RUNS`` (seeds ``0 .. runs-1`` of
    each ``per``: scenario, grid point, condition)."""
    if not 1 <= runs <= MAX_RUNS:
        raise UserError(f"--runs {runs}: need 1 to {MAX_RUNS} runs per {per} (seeds 0..N-1)")


def check_planned(total: int, how: str) -> None:
    """UserError if ``total`` runs (``how``: how they were counted) exceed ``MAX_PLANNED_RUNS``."""
    if total > MAX_PLANNED_RUNS:
        raise UserError(f"{how} = {total} runs, more than the {MAX_PLANNED_RUNS} runs one command "
                        f"plans; split them over several --out directories")


def check_overrides(scenarios: Sequence, ego: str | None,
                    overrides: Sequence[tuple[str, str, str]]) -> None:
    """UserError naming ``--set`` (exit 2) if the overrides would fail every run of a scenario
    in ``aif-sumo run``'s check of them (``resolve_params`` over the ego's ``aif.*`` params and
    the overrides): an unknown name, a value of the wrong type, outside its range or against
    another parameter. Called before anything is written. A scenario that does not load, or
    whose own params are bad without the overrides, is left to its runs, which record why."""
    from ..cosim.scenario import load_scenario
    from ..model.params import check_names_and_types, resolve_params

    if not overrides:
        return
    check_names_and_types(overrides)
    for cfg in scenarios:
        try:
            own = list(load_scenario(Path(cfg), ego).ego_overrides)
            resolve_params(own)
        except UserError:
            continue
        resolve_params(own + list(overrides))


def check_sim_times(scenarios: Sequence, ego: str | None, max_sim_time: float | None) -> None:
    """UserError naming the scenario (exit 2) if its runs may last more simulated time than
    ``max_sim_time`` allows (``scenario.check_sim_time``, as ``aif-sumo run`` checks it), before
    any run starts. A scenario that does not load is left to its runs, which record why."""
    from ..cosim.scenario import check_sim_time, load_scenario

    for cfg in scenarios:
        try:
            scenario = load_scenario(Path(cfg), ego)
        except UserError:
            continue
        check_sim_time(scenario, max_sim_time)


def is_finished(spec: RunSpec) -> bool:
    """The run's files pass :func:`verify_run`: it is finished and need not run again."""
    return verify_run(spec) is None


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _check_files(spec: RunSpec, files: dict[str, bytes] | None = None) -> tuple[str | None, dict]:
    """``(reason, record)``: why the run's trace and summary cannot be trusted (None: they can),
    and what :func:`record_completion` writes: their checksums and the number of trace rows.

    ``files``: the bytes of the summary and trace files (``spec.summary_file``,
    ``spec.trace_file``) if the caller has read them; each file missing from it is read here (and
    added to it). A Parquet file is checked as the CSV of its rows (:func:`_table_text`)."""
    from ..cosim.outputs import SUMMARY_COLUMNS, TRACE_COLUMNS

    run_dir = Path(spec.run_dir)
    files = {} if files is None else files
    summary_file, trace_file = spec.summary_file, spec.trace_file
    try:
        header, rows = _parse_rows(_table_text(run_dir, summary_file, files))
        missing = [c for c in SUMMARY_COLUMNS if c not in header]
        if missing or len(rows) != 1:
            return f"{summary_file} has {len(rows)} rows, missing columns {missing}", {}
        if rows[0].get("run_id") != spec.run_id or any(rows[0].get(c) in (None, "") for c in
                                                         ("outcome", "n_steps", "end_reason")):
            return f"{summary_file} is incomplete", {}
        n_steps = int(rows[0]["n_steps"])
        t_header, t_rows = _parse_rows(_table_text(run_dir, trace_file, files))
        if [c for c in TRACE_COLUMNS if c not in t_header] or len(t_rows) != n_steps:
            return f"{trace_file} has {len(t_rows)} rows for n_steps {n_steps} or lacks columns", {}
        if any(len(r) != len(t_header) or None in r.values() for r in t_rows):
            return f"{trace_file} has rows of the wrong length", {}
    except (OSError, ValueError, UnicodeDecodeError, csv.Error) as exc:
        return f"unreadable files ({type(exc).__name__})", {}
    record = {trace_file: _sha256(files[trace_file]),
              summary_file: _sha256(files[summary_file]), "n_steps": n_steps}
    try:
        record[PREDICTIONS] = _sha256(_file_bytes(run_dir, PREDICTIONS, files))
    except FileNotFoundError:
        pass
    except OSError as exc:
        return f"unreadable {PREDICTIONS} ({type(exc).__name__})", {}
    return None, record


def _file_bytes(run_dir: Path, name: str, files: dict[str, bytes]) -> bytes:
    if name not in files:
        files[name] = (run_dir / name).read_bytes()
    return files[name]


def _table_text(run_dir: Path, name: str, files: dict[str, bytes]) -> bytes:
    """The CSV text of the run's table file ``name``, whichever its format
    (:func:`~aif_controller.cosim.outputs.table_csv_bytes`); its bytes as read kept in ``files``."""
    return table_csv_bytes(run_dir / name, _file_bytes(run_dir, name, files))


def record_completion(spec: RunSpec) -> str | None:
    """Check the files of a run that just ended and record their checksums in ``complete.json``.

    Returns why they fail the check (then nothing is recorded), else None.
    """
    reason, record = _check_files(spec)
    if reason is None:
        write_atomic(Path(spec.run_dir) / COMPLETE_FILE, (json.dumps(record) + "\n").encode())
    return reason


def verify_run(spec: RunSpec, files: dict[str, bytes] | None = None) -> str | None:
    """Why the run's files cannot be trusted, or None: its summary (``summary.csv`` or
    ``summary.parquet``, ``spec.fmt``) with the summary columns, one row of this run; its trace
    with the trace columns and ``n_steps`` rows; both with the
    SHA-256 checksums recorded in ``complete.json`` when the run ended, and ``predictions.npz``
    with its checksum where the run wrote one.

    ``files``: a dict that gets the bytes of the files read (each is read once), for a caller
    that goes on to use them."""
    run_dir = Path(spec.run_dir)
    files = {} if files is None else files
    if not (run_dir / spec.summary_file).is_file():
        return "not finished"
    try:
        recorded = json.loads((run_dir / COMPLETE_FILE).read_text(encoding="utf-8"))
        for name in (spec.trace_file, spec.summary_file, PREDICTIONS):
            if name not in recorded and name == PREDICTIONS:
                if (run_dir / name).exists():
                    return f"{name} is not the run's"
                continue
            if _sha256(_file_bytes(run_dir, name, files)) != recorded[name]:
                return f"{name} changed since the run ended"
    except FileNotFoundError as exc:
        return f"{Path(exc.filename).name} is missing"
    except (OSError, ValueError, KeyError, TypeError):
        return f"no valid {COMPLETE_FILE}"
    return _check_files(spec, files)[0]


def discard_damaged(spec: RunSpec) -> bool:
    """Remove the result files of a run whose files fail :func:`verify_run` (it then runs again)."""
    run_dir = Path(spec.run_dir)
    if not (run_dir / spec.summary_file).exists() or verify_run(spec) is None:
        return False
    for name in (spec.summary_file, COMPLETE_FILE):
        (run_dir / name).unlink(missing_ok=True)
    return True


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if text else type(exc).__name__


def _record_error(spec: RunSpec, message: str) -> None:
    """Write ``error.txt`` of a failed run; a file system that refuses it (a full disk) leaves
    the run unrecorded, which is the same to a resume: not finished, so run again."""
    try:
        write_atomic(Path(spec.run_dir) / ERROR_FILE, (message.rstrip() + "\n").encode())
    except OutputError:
        pass


def execute_run(spec: RunSpec) -> dict:
    """Run one simulation in this process and write its files; never raises for a failed run.

    Meant to run in a run process (libsumo: one simulation at a time per process). Returns
    ``{"run_id", "ok", "error", "outcome"}``; a failure is also written to the run's ``error.txt``.
    """
    from ..cosim.runner import run_scenario

    run_dir = Path(spec.run_dir)
    try:
        for name in (ERROR_FILE, PREDICTIONS, COMPLETE_FILE):  # the runner clears its own files
            (run_dir / name).unlink(missing_ok=True)
        result = run_scenario(Path(spec.sumocfg), run_dir, seed=spec.seed, ego=spec.ego,
                              controller=spec.controller, overrides=spec.overrides,
                              max_sim_time=spec.max_sim_time, fmt=spec.fmt,
                              sumo_outputs=spec.sumo_outputs)
    except (UserError, SimulationError) as exc:
        message = _one_line(exc)
    except Exception as exc:  # a bug or an unexpected SUMO error: keep the batch going
        message = f"{type(exc).__name__}: {_one_line(exc)}"
    else:
        try:
            damaged = record_completion(spec)
        except OutputError as exc:
            damaged = _one_line(exc)
        if damaged is None:
            return {"run_id": spec.run_id, "ok": True, "error": None,
                    "outcome": result.summary.get("outcome")}
        try:
            (run_dir / spec.summary_file).unlink(missing_ok=True)
        except OSError:
            pass
        message = f"the run's files fail their check: {damaged}"
    _record_error(spec, message)
    return {"run_id": spec.run_id, "ok": False, "error": message, "outcome": "error"}


def _package_root() -> Path:
    return Path(__file__).resolve().parents[2]


def run_cli_subprocess(spec: RunSpec) -> dict:
    """The dask task: run one simulation as ``python -m aif_controller run`` and return its files.

    Runs on a worker, into a temporary directory there. Returns ``{"run_id", "ok", "error",
    "files": {name: bytes}}``; the caller writes the files (:func:`store_files`).
    """
    cmd = [sys.executable, "-m", "aif_controller", "run", spec.sumocfg, "--seed", str(spec.seed),
           "--controller", spec.controller]
    if spec.ego:
        cmd += ["--ego", spec.ego]
    for name, value, _source in spec.overrides:
        cmd += ["--set", f"{name}={value}"]
    cmd += ["--format", spec.fmt]
    if spec.sumo_outputs:
        cmd += ["--sumo-output", ",".join(spec.sumo_outputs)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(_package_root()), env.get("PYTHONPATH")) if p)
    with tempfile.TemporaryDirectory(prefix="aif-run-") as tmp:
        proc = subprocess.run(cmd + ["--out", tmp], capture_output=True, text=True, env=env)
        files = {}
        for name in spec.run_files + (spec.summary_file,):
            path = Path(tmp) / name
            if path.is_file():
                files[name] = path.read_bytes()
    error = None
    if proc.returncode != 0 or spec.summary_file not in files:
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        errors = [ln for ln in lines if ln.startswith("aif-sumo: error: ")]
        if errors:
            error = errors[-1][len("aif-sumo: error: "):]
        elif proc.returncode < 0:
            error = f"the run's process died with signal {-proc.returncode}"
            if lines:
                error += f": {lines[-1]}"
        else:
            error = f"the run's process exited with code {proc.returncode}"
            if lines:
                error += f": {lines[-1]}"
        files.pop(spec.summary_file, None)
    return {"run_id": spec.run_id, "ok": error is None, "error": error, "files": files}


def store_files(spec: RunSpec, result: dict) -> dict:
    """Write the files a dask task returned into the run directory (the summary last)."""
    run_dir = Path(spec.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    for name in (spec.summary_file, ERROR_FILE, COMPLETE_FILE) + spec.run_files:
        (run_dir / name).unlink(missing_ok=True)
    files = result.get("files", {})
    for name in spec.run_files:
        if name in files:
            write_atomic(run_dir / name, files[name])
    error = result["error"]
    if result["ok"]:
        write_atomic(run_dir / spec.summary_file, files[spec.summary_file])
        damaged = record_completion(spec)
        if damaged is None:
            outcome = read_rows(run_dir / spec.summary_file)[1][0].get("outcome")
        else:
            (run_dir / spec.summary_file).unlink(missing_ok=True)
            error = f"the run's files fail their check: {damaged}"
    if error is not None:
        _record_error(spec, error)
        outcome = "error"
    return {"run_id": spec.run_id, "ok": error is None, "error": error, "outcome": outcome}


# ---------------------------------------------------------------------------------- aggregates

def read_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """Header and rows of a CSV or Parquet file, every value kept as its CSV text."""
    return _parse_rows(table_csv_bytes(path))


def _parse_rows(data: bytes) -> tuple[list[str], list[dict[str, str]]]:
    """Header and rows of the bytes of a CSV file (UTF-8), every value kept as its text."""
    reader = csv.reader(io.StringIO(data.decode("utf-8"), newline=""))
    header = next(reader, [])
    return header, [dict(zip(header, row)) for row in reader]


def csv_bytes(columns: Sequence[str], rows: Iterable[dict[str, str]]) -> bytes:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([row.get(c, "") for c in columns])
    return buffer.getvalue().encode("utf-8")


def summary_row(spec: RunSpec) -> dict[str, str] | None:
    """The aggregate summary row of a run: its summary, an error row, or None (not run yet)."""
    run_dir = Path(spec.run_dir)
    path = run_dir / spec.summary_file
    files: dict[str, bytes] = {}
    if path.is_file() and verify_run(spec, files) is None:
        header, rows = _parse_rows(_table_text(run_dir, spec.summary_file, files))
        if rows:
            return {**rows[0], "error": ""}
    error = run_dir / ERROR_FILE
    if error.is_file():
        message = " ".join(error.read_text(encoding="utf-8").split())
        return {"run_id": spec.run_id, "scenario": spec.scenario, "variant": spec.variant,
                "seed": str(spec.seed), "outcome": "error", "controller": spec.controller,
                "error": message}
    return None


def write_summary(out: Path, specs: Sequence[RunSpec], rows: dict[str, dict[str, str]]) -> Path:
    """``OUT/summary.csv`` from the rows known so far (``run_id -> row``), in batch order."""
    from ..cosim.outputs import SUMMARY_COLUMNS, SUMMARY_EXTRA_COLUMNS, column_order

    ordered = [rows[s.run_id] for s in specs if s.run_id in rows]
    columns = column_order(ordered, SUMMARY_COLUMNS + SUMMARY_EXTRA_COLUMNS)
    columns = [c for c in columns if c != "error"] + ["error"]
    path = Path(out) / "summary.csv"
    write_atomic(path, csv_bytes(columns, ordered))
    return path


def write_traces(out: Path, specs: Sequence[RunSpec]) -> Path:
    """``OUT/traces.csv``: the trace rows of every finished run, in batch order."""
    from ..cosim.outputs import TRACE_COLUMNS, TRACE_EXTRA_COLUMNS, column_order

    headers, parts = [], []
    for spec in specs:
        files: dict[str, bytes] = {}
        if verify_run(spec, files) is None:
            data = _table_text(Path(spec.run_dir), spec.trace_file, files)
            headers.append(next(csv.reader(io.StringIO(data.decode("utf-8"), newline="")), []))
            parts.append(data)
    columns = column_order(headers, TRACE_COLUMNS + TRACE_EXTRA_COLUMNS)
    path = Path(out) / "traces.csv"
    head = csv_bytes(columns, ())
    if all(data.startswith(head) for data in parts):
        # every trace has the aggregate's header line, so its rows are already the aggregate's
        # text of them (both written by the same csv writer): copied as they are
        write_atomic(path, head + b"".join(data[len(head):] for data in parts))
    else:
        rows = (row for data in parts for row in _parse_rows(data)[1])
        write_atomic(path, csv_bytes(columns, rows))
    return path


def check_layout(out: Path, specs: Sequence[RunSpec]) -> None:
    """UserError naming the first path of the batch directory that is of the wrong kind for
    what the batch writes, replaces or removes there: anything but a file (a directory, say) in
    place of ``batch.json``, ``summary.csv``, ``traces.csv`` or a file of a run directory, or
    anything but a directory in place of ``runs/`` or a directory below it. Called before
    anything is written, so that a damaged batch directory is refused whole and its results are
    left as they are."""
    from ..cosim.outputs import LOCK_FILE, check_kind

    out = Path(out)
    fix = "remove it, or use another --out directory"
    for name in (STATE_FILE, "summary.csv", "traces.csv", LOCK_FILE, KIND_FILE):
        check_kind(out / name, True, "the batch", fix)
    root = out.resolve()
    checked: set[Path] = set()
    for spec in specs:
        run_dir = Path(spec.run_dir)
        try:
            parts = run_dir.relative_to(root).parts
        except ValueError:
            parts = ()
        dirs = [root.joinpath(*parts[:k]) for k in range(1, len(parts) + 1)] or [run_dir]
        for d in dirs:
            if d not in checked:
                checked.add(d)
                check_kind(d, False, "the batch", fix)
        if run_dir.is_dir():
            for name in spec.run_files + (spec.summary_file, ERROR_FILE, COMPLETE_FILE, LOCK_FILE):
                check_kind(run_dir / name, True, "the batch", fix)


def check_state(out: Path, specs: Sequence[RunSpec], controller: str, ego: str | None,
                overrides, extra: dict | None = None, kind: str | None = None) -> None:
    """Refuse to resume a batch directory made with other settings, of another kind or damaged
    (:func:`check_layout`); record the settings and the kind.

    ``extra``: further settings that must match too (JSON-serialisable; a sweep's grid).
    ``kind``: what the directory holds (``outputs.KINDS``; by default ``reproduction`` when
    ``extra`` names a ``paper``, else ``batch``), recorded in ``.aif-sumo.kind``: another kind of
    command refuses the directory (:func:`~aif_controller.cosim.outputs.claim_kind`).
    """
    check_layout(out, specs)
    claim_kind(out, kind or ("reproduction" if "paper" in (extra or {}) else "batch"))
    state = {"controller": controller, "ego": ego,
             "overrides": [[name, value] for name, value, _ in overrides], **(extra or {})}
    if specs:  # the files the runs write; recorded where they differ from the defaults
        outputs = {"format": specs[0].fmt, "sumo_output": list(specs[0].sumo_outputs)}
        state.update({k: v for k, v in outputs.items() if v != OUTPUT_DEFAULTS[k]})
    path = Path(out) / STATE_FILE
    old_scenarios: dict[str, str] = {}
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = {}
        old_scenarios = old.get("scenarios", {})
        wanted = {**OUTPUT_DEFAULTS, **state} if specs else state
        previous = {k: old.get(k, OUTPUT_DEFAULTS.get(k)) for k in wanted}
        if old and previous != wanted:
            shown = [k for k in wanted if k in state or previous[k] != wanted[k]]
            raise UserError(f"{out}: holds runs made with {({k: previous[k] for k in shown})}, not "
                            f"{({k: wanted[k] for k in shown})}; resuming would mix them. Use "
                            f"another --out directory, or delete {out} to start again")
    scenarios = dict(old_scenarios)
    scenarios.update({f"{s.scenario}/{s.variant}": s.sumocfg for s in specs})
    state["scenarios"] = scenarios
    write_atomic(path, (json.dumps(state, indent=2) + "\n").encode())




def _remove_stale_temporaries(out: Path, specs: Sequence[RunSpec]) -> None:
    """Temporary files a killed batch left behind (never read: a finished file is always whole)."""
    dirs = [Path(out)] + [Path(s.run_dir) for s in specs if not is_finished(s)]
    for d in dirs:
        for tmp in d.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)
        for tmp in d.glob("*.tmp.npz"):
            tmp.unlink(missing_ok=True)


def load_state(out: Path) -> dict:
    """``OUT/batch.json`` (settings and ``scenarios``: ``"scenario/variant" -> sumocfg``), or {}."""
    try:
        return json.loads((Path(out) / STATE_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


# ------------------------------------------------------------------------------------ executors

class _Progress:
    def __init__(self, total: int, done: int, collisions: int, errors: int, enabled: bool):
        from tqdm import tqdm

        self.collisions, self.errors = collisions, errors
        self.bar = tqdm(total=total, initial=done, unit="run", disable=not enabled,
                        dynamic_ncols=True, desc="runs")
        self._postfix()

    def _postfix(self):
        self.bar.set_postfix(collisions=self.collisions, errors=self.errors, refresh=False)

    def update(self, outcome: str | None):
        self.collisions += outcome == "collision"
        self.errors += outcome == "error"
        self._postfix()
        self.bar.update(1)

    def close(self):
        self.bar.close()


def _worker(conn) -> None:
    """Entry point of a run process: run each spec received, send its result back; ``None``
    (or a closed pipe) ends it.

    Ctrl-C reaches the whole process group: the batch process stops its run processes itself
    (SIGTERM), after which it writes the aggregates, and a run process dies with the batch
    process even when that is killed outright, so that no run writes on after the batch
    directory's lock is released."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):
            break
        if spec is None:
            break
        conn.send(execute_run(spec))
    conn.close()


def _die_with_parent() -> None:
    """Linux: this process gets SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)``)."""
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pipe closing still ends it after its run
        pass
    import multiprocessing

    parent = multiprocessing.parent_process()
    if parent is not None and os.getppid() != parent.pid:  # it died before the request
        os._exit(1)


def _stop_processes(procs) -> None:
    """Terminate ``procs`` and wait until every one has ended (killed if it does not)."""
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(5)
        if proc.is_alive():
            proc.kill()
            proc.join()


def _run_local(todo: list[RunSpec], jobs: int, on_done) -> None:
    """At most ``jobs`` runs at a time, in at most ``jobs`` ``spawn`` processes that take one
    run after another (module docstring, "Process isolation")."""
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")
    queue = list(todo)
    busy: dict = {}  # pipe -> (process, spec)

    def start():
        here, there = ctx.Pipe()
        proc = ctx.Process(target=_worker, args=(there,), daemon=True, name="aif-run")
        proc.start()
        there.close()
        return proc, here

    def stop(proc, conn):
        try:
            conn.send(None)
        except OSError:
            pass
        conn.close()
        proc.join(10)
        if proc.is_alive():
            proc.terminate()
            proc.join()

    try:
        while queue or busy:
            while queue and len(busy) < jobs:
                proc, conn = start()
                spec = queue.pop(0)
                conn.send(spec)
                busy[conn] = (proc, spec)
            for conn in wait(list(busy)):
                proc, spec = busy.pop(conn)
                try:
                    result = conn.recv()
                except (EOFError, OSError):
                    result = None
                if result is None:  # died without reporting: a crash (of SUMO, say) or a kill
                    conn.close()
                    proc.join()
                    code = proc.exitcode
                    how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                    message = (f"the run's process died ({how}) before finishing; see sumo.log in "
                               f"the run directory")
                    _record_error(spec, message)
                    result = {"run_id": spec.run_id, "ok": False, "error": message, "outcome": "error"}
                elif result["ok"] and queue:
                    # the process takes its next run before this one's bookkeeping, not after it
                    following = queue.pop(0)
                    try:
                        conn.send(following)
                    except OSError:  # it died after reporting: the run goes to another process
                        queue.insert(0, following)
                        stop(proc, conn)
                    else:
                        busy[conn] = (proc, following)
                else:  # a failed run's process is not reused; none is needed when all are given out
                    stop(proc, conn)
                on_done(spec, result)
    except BaseException:
        # interrupted: end the runs in flight, and wait for them, before the lock is released;
        # their directories have no summary.csv, so a re-run redoes them
        _stop_processes([proc for proc, _ in busy.values()])
        for conn in busy:
            conn.close()
        raise


def check_scheduler(scheduler: str | None) -> str:
    """``scheduler`` if it is a dask scheduler address with a host and a port, else a UserError."""
    from urllib.parse import urlsplit

    if not scheduler:
        raise UserError("--executor dask: give the cluster's scheduler with --scheduler "
                        "tcp://HOST:PORT")
    try:
        parts = urlsplit(scheduler if "://" in scheduler else f"tcp://{scheduler}")
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname or port is None:
        raise UserError(f"--scheduler {scheduler}: expected a dask scheduler address with a port, "
                        f"e.g. tcp://10.0.0.5:8786")
    return scheduler


def _run_dask(todo: list[RunSpec], scheduler: str | None, client, on_done) -> None:
    try:
        import distributed
    except ModuleNotFoundError:
        raise UserError("--executor dask needs dask.distributed: pip install 'dask[distributed]'") from None
    own_client = client is None
    if own_client:
        check_scheduler(scheduler)
        try:
            client = distributed.Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise UserError(f"--scheduler {scheduler}: cannot reach the dask scheduler "
                            f"({_one_line(exc)})") from None
    futures = {}
    try:
        for spec in todo:
            # pure=False: a re-run of a failed run must run again, not reuse a cached result
            fut = client.submit(run_cli_subprocess, spec, pure=False,
                                key=f"aif-run-{spec.run_id.replace('/', '-')}-{time.time_ns()}")
            futures[fut] = spec
        for fut in distributed.as_completed(futures):
            spec = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:  # the task itself failed (worker lost, ...)
                message = f"dask task failed: {type(exc).__name__}: {_one_line(exc)}"
                result = {"run_id": spec.run_id, "ok": False, "error": message, "files": {}}
            on_done(spec, store_files(spec, result))
    except BaseException:
        client.cancel(list(futures))
        raise
    finally:
        if own_client:
            client.close()


# ------------------------------------------------------------------------------------------ API

def run_batch(scenarios: Sequence, runs: int, jobs: int, out, controller: str = "active_inference",
              overrides: Sequence[tuple[str, str, str]] = (), executor: str = "local",
              scheduler: str | None = None, client=None, ego: str | None = None,
              progress: bool = True, kind: str = "batch", max_sim_time: float | None = None,
              fmt: str = "csv", sumo_outputs: Sequence[str] = ()):
    """Run seeds ``0 .. runs-1`` of every scenario; return the aggregated summary (DataFrame).

    ``scenarios``: paths of ``.sumocfg`` files. ``jobs``: simulations at a time (local executor).
    ``overrides``: ``(name, value, source)`` parameter overrides as from ``--set``. ``executor``:
    ``"local"`` (process pool) or ``"dask"`` (``client``, a ``distributed.Client``, or a new one
    connected to ``scheduler``). Finished runs in ``out`` are skipped (see the module docstring).
    Writes ``out/summary.csv`` and ``out/traces.csv``, also when interrupted. ``kind``: what
    ``out`` is recorded as holding (:func:`check_state`; ``reproduction`` for a reproduction).
    ``max_sim_time``: each run's bound on simulated time (s; ``run --max-sim-time``), checked
    against every scenario before any run starts. ``fmt``, ``sumo_outputs``: the files each run
    writes (``run --format``, ``--sumo-output``); the aggregates are CSV whatever ``fmt``.
    """
    check_run_settings(controller, jobs, executor, scenarios)
    out = Path(out)
    overrides = tuple(tuple(o) for o in overrides)
    specs = plan_runs(scenarios, runs, out, controller, ego, overrides, max_sim_time, fmt,
                      sumo_outputs)
    prepare_directory(out, specs, scenarios, controller, ego, overrides, kind,
                      max_sim_time=max_sim_time)
    return execute_specs(specs, out, jobs, executor=executor, scheduler=scheduler, client=client,
                         progress=progress)


def check_run_settings(controller: str, jobs: int, executor: str = "local",
                       scenarios: Sequence = ()) -> None:
    """The start-up checks of every command that runs a set of runs (batch, sweep, reproduce),
    before anything is planned: a known controller and executor, at least one job, and every
    scenario named on the command line an existing file (a typo there is not a failing run)."""
    from ..cosim.controllers import check_controller

    if executor not in EXECUTORS:
        raise UserError(f"--executor {executor}: choose one of {', '.join(EXECUTORS)}")
    check_controller(controller)
    if jobs < 1:
        raise UserError(f"--jobs {jobs}: need at least one")
    for cfg in scenarios:
        if not Path(cfg).is_file():
            raise UserError(f"{cfg}: scenario not found (expected a .sumocfg file)")


def prepare_directory(out: Path, specs: Sequence[RunSpec], scenarios: Sequence, controller: str,
                      ego: str | None, overrides, kind: str, extra: dict | None = None,
                      max_sim_time: float | None = None) -> None:
    """The checks after planning and before the first write, in their order: the ``--set``
    overrides against every scenario (:func:`check_overrides`) and its simulated time against
    ``max_sim_time`` (:func:`check_sim_times`), then the output directory created and its
    layout, kind and settings checked and recorded (:func:`check_state`)."""
    check_overrides(scenarios, ego, overrides)
    check_sim_times(scenarios, ego, max_sim_time)
    make_directory(out)
    check_state(out, specs, controller, ego, overrides, extra=extra, kind=kind)


def execute_specs(specs: Sequence[RunSpec], out, jobs: int, executor: str = "local",
                  scheduler: str | None = None, client=None, progress: bool = True):
    """Run every spec that is not finished yet and aggregate ``out/summary.csv`` and
    ``out/traces.csv`` (see the module docstring); return the aggregated summary (DataFrame).

    The part of a batch after planning, shared by ``batch`` and ``sweep``: ``specs`` have unique
    ``run_id``s and their own run directories. The batch directory is held exclusively meanwhile.
    """
    out = Path(out)
    with claim_directory(out):
        return _execute_claimed(specs, out, jobs, executor, scheduler, client, progress)


def _execute_claimed(specs, out: Path, jobs: int, executor, scheduler, client, progress):
    import pandas as pd

    _remove_stale_temporaries(out, specs)
    for spec in specs:  # a damaged run is run again, never trusted
        discard_damaged(spec)
    rows: dict[str, dict[str, str]] = {}
    for spec in specs:
        row = summary_row(spec)
        if row is not None and is_finished(spec):
            rows[spec.run_id] = row
    todo = [s for s in specs if not is_finished(s)]
    for spec in todo:  # an earlier failure stays recorded until the retry ends
        row = summary_row(spec)
        if row is not None:
            rows[spec.run_id] = row
    write_summary(out, specs, rows)

    done_outcomes = [rows[s.run_id].get("outcome") for s in specs if is_finished(s)]
    bar = _Progress(len(specs), len(specs) - len(todo), done_outcomes.count("collision"), 0, progress)

    def on_done(spec: RunSpec, result: dict) -> None:
        row = summary_row(spec)
        if row is not None:
            rows[spec.run_id] = row
        write_summary(out, specs, rows)
        bar.update(result.get("outcome"))

    try:
        if todo:
            if executor == "local":
                _run_local(todo, jobs, on_done)
            else:
                _run_dask(todo, scheduler, client, on_done)
    finally:
        bar.close()
        # a run that ended on disk just before an interruption, unreported, is finished too:
        # both aggregates are read from the same run directories (the run processes are over)
        for spec in todo:
            row = summary_row(spec)
            if row is not None:
                rows[spec.run_id] = row
        write_summary(out, specs, rows)
        write_traces(out, specs)
    return pd.read_csv(out / "summary.csv", keep_default_na=True)


# --------------------------------------------------------------------------------- command line

def add_batch_parser(sub) -> None:
    p = sub.add_parser(
        "batch", help="run seeds 0..N-1 of each scenario in parallel; resumable",
        description="Run seeds 0..N-1 of each scenario, one fresh process per simulation, into "
                    "OUT/runs/<scenario>/<variant>/seed<N>/, and aggregate OUT/traces.csv and "
                    "OUT/summary.csv. Re-running the same command skips finished runs.")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO.sumocfg", help="SUMO configuration files")
    p.add_argument("--runs", type=int, required=True, metavar="N", help="seeds 0..N-1 of each scenario")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    add_run_options(p)
    add_executor_options(p)
    p.set_defaults(func=_cmd_batch)


def add_executor_options(p) -> None:
    """Options that choose where and how many runs execute (batch, sweep and reproduce)."""
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="J",
                   help="simulations at a time with the local executor (default: CPU count)")
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local process pool (default) or an existing dask.distributed cluster")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="dask scheduler address, e.g. tcp://10.0.0.5:8786 (with --executor dask)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_run_options(p) -> None:
    """Options that choose how each run is configured (batch)."""
    add_controller_option(p)
    add_ego_option(p)
    add_set_option(p, every_run=True)
    add_max_sim_time_option(p, every_run=True)
    add_output_options(p, every_run=True)
    p.add_argument("--save-predictions", action="store_true",
                   help="each run also writes predictions.npz (the planned ego path and the "
                        "particle predictions; for the trajectory figures)")


def summary_line(summary) -> str:
    """The batch's outcomes in one line, the arrivals, and a warning where SUMO recorded
    collisions of the ego that the footprints did not see (``docs/outputs.md``)."""
    counts = summary["outcome"].value_counts()
    parts = [f"{counts.get(k, 0)} {k}" for k in ("collision", "avoided", "no_conflict", "error")
             if counts.get(k, 0) or k != "error"]
    line = f"{len(summary)} runs: " + ", ".join(parts)

    def column(name):
        return [float(v) for v in summary[name] if v == v] if name in summary else []

    if "arrived" in summary:
        line += f"; {int(sum(column('arrived')))} arrived"
    unseen = [v for v in column("sumo_ego_collisions_unseen") if v > 0]
    if unseen:
        line += (f"; warning: in {len(unseen)} run{'s' if len(unseen) > 1 else ''} SUMO "
                 f"recorded collisions of the ego that the footprints did not see "
                 f"(sumo_ego_collisions_unseen)")
    return line


def _cmd_batch(args) -> int:
    t0 = time.perf_counter()
    if args.executor == "dask":
        check_scheduler(args.scheduler)
    summary = run_batch(args.scenarios, args.runs, args.jobs, args.out, controller=args.controller,
                        overrides=overrides_from_args(args), executor=args.executor,
                        scheduler=args.scheduler, ego=args.ego, progress=not args.no_progress,
                        max_sim_time=args.max_sim_time, fmt=args.table_format,
                        sumo_outputs=args.sumo_output)
    out = Path(args.out)
    print(summary_line(summary))
    print(f"summary: {out / 'summary.csv'}")
    print(f"traces:  {out / 'traces.csv'}")
    errors = summary[summary["outcome"] == "error"]
    for _, row in errors.head(5).iterrows():
        print(f"  {row['run_id']}: {row['error']}", file=sys.stderr)
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    return 1 if len(errors) else 0

