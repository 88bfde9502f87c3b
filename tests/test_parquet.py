"""``--format parquet``: the trace and summary as Parquet files of the CSV's rows, typed
(docs/outputs.md, Parquet), read back as the CSV of the same run, and never trusted damaged."""
import io
import math
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from aif_controller.cosim.outputs import csv_bytes, parquet_bytes, table_csv_bytes
from aif_controller.experiments.batch import run_batch
from conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
BRAKING = ROOT / "scenarios" / "lead_vehicle_braking" / "v10_thw1.0.sumocfg"
LATERAL = ROOT / "scenarios" / "lateral_incursion" / "compliant.sumocfg"


def random_rows(rng, n=40):
    """Rows with every kind of value the runner writes: numpy and Python numbers, NaN, None,
    infinities, -0, booleans, strings that need CSV quoting, and columns that mix them."""
    rows = []
    for k in range(n):
        rows.append({
            "step": k if k % 2 else np.int64(k),
            "time": float(rng.normal()) * 10 ** int(rng.integers(-8, 8)),
            "maybe": None if k % 3 == 0 else (math.nan if k % 3 == 1 else np.float32(rng.normal())),
            "flag": bool(rng.integers(2)) if k % 2 else np.bool_(rng.integers(2)),
            "int_or_none": None if k % 5 == 0 else int(rng.integers(-10, 10)),
            "int_or_float": int(k) if k % 2 else float(k) + 0.25,
            "bool_or_int": True if k % 2 else 3,
            "text": ["a", "b,c", 'q"uote', "", None, "x y\n"][k % 6],
            "mixed": [1, "b", 2.5, None][k % 4],
            "signed_zero": -0.0,
            "inf": [math.inf, -math.inf, 1.0][k % 3],
            "empty": None,
        })
    return rows


def test_parquet_of_rows_reads_back_as_their_csv_bytes():
    rng = np.random.default_rng(7)
    rows = random_rows(rng)
    columns = list(rows[0])
    data = parquet_bytes(rows, columns)
    assert table_csv_bytes(Path("t.parquet"), data) == csv_bytes(rows, columns)
    assert parquet_bytes(rows, columns) == data  # no timestamp: the same rows, the same bytes
    schema = pq.read_schema(pa.BufferReader(data))
    types = {f.name: f.type for f in schema}
    assert types == {
        "step": pa.int64(), "time": pa.float64(), "maybe": pa.float64(), "flag": pa.bool_(),
        "int_or_none": pa.int64(), "int_or_float": pa.float64(), "bool_or_int": pa.int64(),
        "text": pa.string(), "mixed": pa.string(), "signed_zero": pa.float64(),
        "inf": pa.float64(), "empty": pa.float64()}
    table = pq.read_table(pa.BufferReader(data))
    # an empty CSV field is a null, never a made-up value
    assert table.column("maybe").null_count == sum(k % 3 != 2 for k in range(len(rows)))
    assert table.column("text").null_count == sum(k % 6 in (3, 4) for k in range(len(rows)))
    assert table.column("empty").null_count == len(rows)
    # the numbers are the CSV's, not closer ones: pandas reads the same floats from both
    text = pd.read_csv(io.BytesIO(csv_bytes(rows, columns)))
    for column in ("time", "maybe", "int_or_float"):
        pd.testing.assert_series_equal(table.column(column).to_pandas(), text[column],
                                       check_names=False, check_exact=True)


def test_a_csv_file_is_read_as_its_bytes(tmp_path):
    path = tmp_path / "trace.csv"
    path.write_bytes(b"a,b\n1,\n")
    assert table_csv_bytes(path) == b"a,b\n1,\n"


def compare_frames(parquet: Path, csv: Path):
    """The Parquet file read by pandas equals the CSV file read by pandas, dtype for dtype; a
    bool column (the CSV writes 1 and 0) equals the CSV's integers, and a float column that
    pandas took for integers (every value whole) its values."""
    got = pd.read_parquet(parquet)
    want = pd.read_csv(csv, low_memory=False)
    assert list(got.columns) == list(want.columns)
    types = {f.name: f.type for f in pq.read_schema(parquet)}
    for column in want.columns:
        g, w = got[column], want[column]
        if types[column] == pa.bool_():
            assert g.dtype == bool and w.dtype == np.int64, column
            g = g.astype(np.int64)
        elif types[column] == pa.string():
            assert pd.api.types.is_string_dtype(g), column
        elif types[column] == pa.float64() and w.dtype == np.int64:
            w = w.astype(np.float64)  # whole numbers only (a heading of 0): pandas guesses ints
        pd.testing.assert_series_equal(g, w, obj=column, check_exact=True)


@pytest.mark.parametrize("controller", ["active_inference", "constant"])
def test_a_parquet_run_is_the_csv_run(tmp_path, controller):
    runs = {}
    for fmt in ("csv", "parquet", "parquet"):
        out = tmp_path / f"{fmt}{len(runs)}"
        proc = run_cli("run", BRAKING, "--out", out, "--controller", controller, "--format", fmt,
                       timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert f"trace:   {out / f'trace.{fmt}'}" in proc.stdout
        assert sorted(p.name for p in out.glob("trace*")) == [f"trace.{fmt}"]
        runs[out] = fmt
    csv_out, first, second = runs
    for stem in ("trace", "summary"):
        compare = compare_frames if stem == "trace" else None
        parquet, csv = first / f"{stem}.parquet", csv_out / f"{stem}.csv"
        if compare:
            compare(parquet, csv)
            assert table_csv_bytes(parquet) == csv.read_bytes()
            # the same seed, byte for byte
            assert parquet.read_bytes() == (second / "trace.parquet").read_bytes()
        else:
            got = pd.read_csv(io.BytesIO(table_csv_bytes(parquet)))
            want = pd.read_csv(csv)
            pd.testing.assert_frame_equal(got.drop(columns="wall_seconds"),
                                          want.drop(columns="wall_seconds"))
    types = {f.name: f.type for f in pq.read_schema(first / "trace.parquet")}
    assert (types["step"], types["time"], types["collision"], types["run_id"]) == (
        pa.int64(), pa.float64(), pa.bool_(), pa.string())


def test_a_run_in_another_format_leaves_only_its_own_files(tmp_path):
    out = tmp_path / "run"
    for fmt in ("csv", "parquet"):
        proc = run_cli("run", LATERAL, "--out", out, "--controller", "constant", "--format", fmt)
        assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(("trace", "summary"))) == [
        "summary.parquet", "trace.parquet"]


def test_a_parquet_batch_aggregates_and_distrusts_a_damaged_run(tmp_path, capsys):
    out = tmp_path / "batch"
    run_batch([LATERAL], runs=2, jobs=1, out=out, controller="constant", progress=False,
              fmt="parquet")
    run_dirs = sorted((out / "runs" / "lateral_incursion" / "compliant").iterdir())
    assert [sorted(p.name for p in d.iterdir()) for d in run_dirs] == [
        [".aif-sumo.lock", "complete.json", "summary.parquet", "sumo.log", "trace.parquet"]] * 2
    traces = (out / "traces.csv").read_bytes()
    texts = [table_csv_bytes(d / "trace.parquet") for d in run_dirs]
    head = texts[0].split(b"\n", 1)[0] + b"\n"
    assert traces == head + b"".join(t[len(head):] for t in texts)
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary.outcome) == ["no_conflict", "no_conflict"] and summary.error.isna().all()

    # a truncated trace (not a Parquet file any more) and an edited one that still reads: both
    # runs run again, and their files are the run's again
    damaged = run_dirs[0] / "trace.parquet"
    good = damaged.read_bytes()
    damaged.write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match="trace.parquet: not a readable Parquet file"):
        table_csv_bytes(damaged)
    rows = pq.read_table(run_dirs[1] / "trace.parquet").to_pylist()
    rows[0]["ego_x"] += 1.0
    edited = run_dirs[1] / "trace.parquet"
    edited.write_bytes(parquet_bytes(rows, list(rows[0])))
    mtimes = {d: (d / "summary.parquet").stat().st_mtime_ns for d in run_dirs}
    run_batch([LATERAL], runs=2, jobs=1, out=out, controller="constant", progress=False,
              fmt="parquet")
    assert damaged.read_bytes() == good
    assert table_csv_bytes(edited) == texts[1]
    assert all((d / "summary.parquet").stat().st_mtime_ns != mtimes[d] for d in run_dirs)
    assert (out / "traces.csv").read_bytes() == traces


def test_a_batch_refuses_to_resume_in_another_format(tmp_path):
    out = tmp_path / "batch"
    run_batch([LATERAL], runs=1, jobs=1, out=out, controller="constant", progress=False)
    proc = run_cli("batch", LATERAL, "--runs", "1", "--jobs", "1", "--out", out, "--controller",
                   "constant", "--no-progress", "--format", "parquet")
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "'format': 'csv'" in lines[0] and "'format': 'parquet'" in lines[0]
