"""Damaged batch outputs: `plot` refuses them with one error line and exit 2, and a sweep whose
grid point failed in every run still draws its figure. The batches are written by hand, small."""
import csv
import io
import math
from pathlib import Path

import pandas as pd
import pytest

from aif_controller import cli
from aif_controller.experiments.sweep import _read_frame, plot_sweep

ROOT = Path(__file__).resolve().parents[1]
LI = ROOT / "scenarios" / "lateral_incursion" / "noncompliant.sumocfg"
NAN = math.nan
TRACE_HEADER = ["run_id", "scenario", "variant", "seed", "step", "time", "ego_x", "ego_y",
                "ego_heading", "ego_speed", "ego_accel", "ego_steer_rate", "other_id", "other_x",
                "other_y", "other_heading", "other_speed", "surprise", "p_collision", "collision"]
SUMMARY_HEADER = ["run_id", "scenario", "variant", "seed", "outcome", "n_steps",
                  "sumo_collisions", "error"]
STEPS = 11


def csv_text(header, rows) -> str:
    """The text of a CSV file as the project writes one (``\\n`` after every line, NaN empty)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow(["" if isinstance(v, float) and math.isnan(v) else v for v in row])
    return buffer.getvalue()


def trace_rows(seed: int, collides: bool):
    rid = f"li/nc/seed{seed}"
    rows = []
    for k in range(STEPS):
        last = collides and k == STEPS - 1
        rows.append([rid, "li", "nc", seed, k, 0.2 * k, 3.0 * k, 0.1 * seed * k, 0.0, 15.0 - k,
                     -1.0, NAN if last else 0.0, "car", 60.0 - 2.0 * k, 1.0, math.pi, 10.0,
                     NAN if last else 0.5, NAN if last else 0.1, int(last)])
    return rows


def trace_lines() -> list[str]:
    return csv_text(TRACE_HEADER, trace_rows(0, False) + trace_rows(1, True)).splitlines(True)


def summary_lines() -> list[str]:
    rows = [["li/nc/seed0", "li", "nc", 0, "avoided", STEPS, "", ""],
            ["li/nc/seed1", "li", "nc", 1, "collision", STEPS,
             "t=2.00 ego->car (collision), 1 record", ""],
            ["li/nc/seed2", "li", "nc", 2, "error", "", "", "the run failed"]]
    return csv_text(SUMMARY_HEADER, rows).splitlines(True)


def write_batch(out: Path, traces: str | bytes | None = None, summary: str | None = None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    for name, text in (("traces.csv", traces), ("summary.csv", summary)):
        text = "".join(trace_lines() if name == "traces.csv" else summary_lines()) \
            if text is None else text
        (out / name).write_bytes(text if isinstance(text, bytes) else text.encode())
    return out


def set_field(lines: list[str], line: int, column: str, value: str) -> str:
    """The text of ``lines`` with ``column`` set to ``value`` on line ``line`` (the header is 1)."""
    header = lines[0].rstrip("\n").split(",")
    fields = lines[line - 1].rstrip("\n").split(",")
    fields[header.index(column)] = value
    return "".join(lines[:line - 1] + [",".join(fields) + "\n"] + lines[line:])


def plot_error(capsys, out: Path) -> str:
    """The one error line of ``aif-sumo plot out`` (exit 2, nothing drawn)."""
    assert cli.main(["plot", str(out)]) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("aif-sumo: error: "), err
    assert "Traceback" not in err
    assert not list((out / "figures").glob("*.png"))
    return lines[0]


def test_a_whole_batch_plots(tmp_path, capsys):
    """The well-formed batch of these tests: NaN planner columns on the collision instant, a
    failed run, a quoted field with a comma; all accepted."""
    out = write_batch(tmp_path / "b")
    assert cli.main(["plot", str(out)]) == 0
    assert sorted(p.name for p in (out / "figures").glob("*.png")) == [
        "li_kinematics.png", "li_trajectories.png"]


def lines_without(run: str) -> str:
    return "".join(ln for ln in trace_lines() if f"/{run}," not in ln)


T, S = "traces.csv", "summary.csv"
DAMAGE = {
    # a run the summary lists has no rows (the file cut at a line between two runs)
    "traces_cut_before_a_run": (lambda: dict(traces=lines_without("seed1")), T, "li/nc/seed1"),
    "summary_names_a_run_not_traced": (lambda: dict(summary="".join(
        summary_lines() + [summary_lines()[1].replace("seed0", "seed7")])), T, "li/nc/seed7"),
    "inf_ego_speed": (lambda: dict(traces=set_field(trace_lines(), 5, "ego_speed", "inf")),
                      T, "line 5: ego_speed is inf"),
    "traces_cut_mid_line": (lambda: dict(traces="".join(trace_lines())[:-7]), T, "cut short"),
    "short_row": (lambda: dict(traces="".join(
        ln if i != 8 else ",".join(ln.split(",")[:12]) + "\n"
        for i, ln in enumerate(trace_lines()))), T, "line 9 has 12 fields, the header 20"),
    "rows_appended_twice": (lambda: dict(traces="".join(trace_lines() + trace_lines()[-3:])),
                            T, "twice"),
    "rows_of_a_run_missing": (lambda: dict(traces="".join(
        ln for i, ln in enumerate(trace_lines()) if i not in (4, 5))), T, "n_steps"),
    "empty_ego_x": (lambda: dict(traces=set_field(trace_lines(), 3, "ego_x", "")),
                    T, "line 3: ego_x is empty"),
    "nan_time": (lambda: dict(traces=set_field(trace_lines(), 3, "time", "nan")), T, "time is"),
    "empty_line": (lambda: dict(traces="".join(trace_lines()[:4] + ["\n"] + trace_lines()[4:])),
                   T, "line 5 is empty"),
    "nul_bytes": (lambda: dict(traces="".join(trace_lines()).encode() + b"\0\0\0"), T, "NUL"),
    "summary_cut_mid_row": (lambda: dict(summary="".join(summary_lines())[:-30]), S, "cut short"),
    "summary_short_row": (lambda: dict(summary="".join(summary_lines()[:2]) + "li/nc/seed1,li\n"),
                          S, "has 2 fields"),
    "unclosed_quote": (lambda: dict(summary="".join(summary_lines()) + '"li/nc/seed3,li,nc\n'),
                       S, "not closed"),
    "header_only_traces": (lambda: dict(traces=trace_lines()[0]), T, "2 finished runs"),
    "unknown_outcome": (lambda: dict(summary="".join(summary_lines()).replace(
        ",avoided,", ",zzz,")), S, "outcome 'zzz'"),
    "run_listed_twice": (lambda: dict(summary="".join(summary_lines() + summary_lines()[1:2])),
                         S, "listed twice"),
    "other_x_inf": (lambda: dict(traces=set_field(trace_lines(), 2, "other_x", "-inf")),
                    T, "other_x is -inf"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_plot_refuses_damaged_aggregates(case, tmp_path, capsys):
    make, name, says = DAMAGE[case]
    out = write_batch(tmp_path / "b", **make())
    line = plot_error(capsys, out)
    assert f"{out / name}:" in line and says in line, line
    assert "re-run the `aif-sumo batch`" in line, line


def test_traces_without_finished_runs_plot_nothing(tmp_path, capsys):
    """A header alone is whole when the summary has no finished run: nothing to plot, exit 0."""
    summary = "".join(summary_lines()[:1] + summary_lines()[3:])
    out = write_batch(tmp_path / "b", traces=trace_lines()[0], summary=summary)
    assert cli.main(["plot", str(out)]) == 0
    assert "no finished runs to plot" in capsys.readouterr().out


# -- sweep ------------------------------------------------------------------------------------
def sweep_summary(path: Path, header, rows) -> Path:
    path.write_text(csv_text(header, rows))
    return path


MEASURES = ["runs", "errors", "collision_rate", "mean_max_arousal", "mean_min_valence"]


def test_sweep_figure_marks_a_grid_point_whose_runs_all_failed(tmp_path):
    """The value ``nan`` (as written on the command line) of a point whose runs failed: the point
    is read as text and marked, not looked up as a missing value."""
    path = sweep_summary(tmp_path / "one.csv", ["point", "vType:car:length"] + MEASURES,
                         [["length=nan", "nan", 0, 1, "", "", ""]])
    summary = _read_frame(path, ["vType:car:length"])
    assert list(summary["vType:car:length"]) == ["nan"]
    assert plot_sweep(summary, ["vType:car:length"], tmp_path / "one.png").stat().st_size > 1000
    two = sweep_summary(tmp_path / "two.csv", ["point", "a", "b"] + MEASURES, [
        ["a=nan+b=1", "nan", "1", 0, 1, "", "", ""], ["a=nan+b=2", "nan", "2", 0, 1, "", "", ""],
        ["a=4+b=1", "4", "1", 1, 0, 0.0, 0.2, -1.0], ["a=4+b=2", "4", "2", 1, 0, 1.0, 0.3, -2.0]])
    frame = _read_frame(two, ["a", "b"])
    assert plot_sweep(frame, ["a", "b"], tmp_path / "two.png").stat().st_size > 1000
    # the same frames as pandas reads them by default (NaN values) draw as well
    assert plot_sweep(pd.read_csv(path), ["vType:car:length"], tmp_path / "n1.png") is not None
    assert plot_sweep(pd.read_csv(two), ["a", "b"], tmp_path / "n2.png") is not None


def test_sweep_whose_only_point_fails_writes_its_figure(tmp_path, capsys):
    out = tmp_path / "s"
    # a length the scenario's checks pass and the run refuses once the ego has departed
    # (outside the driver model's [1, 25] m)
    code = cli.main(["sweep", str(LI), "--vary", "vType:car:length=30", "--runs", "1",
                     "--jobs", "1", "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert code == 1, captured.err  # the failed run, recorded in its run directory
    assert "Traceback" not in captured.err
    assert (out / "sweep.png").stat().st_size > 1000
    assert pd.read_csv(out / "sweep_summary.csv").runs.tolist() == [0]
