"""The findings toolkit both paper reports are written with (:mod:`.papers`).

A paper's report is the same pipeline whichever paper it checks: the batch's finished runs
(:func:`load_finished`), one row of measures per run (:func:`per_run`, built from the planning
rows of its trace with :func:`plan_rows`, :func:`first`, :func:`brakes`, :func:`label_sequence`
and :func:`label_changes`), the paper's findings as a table of :class:`Check` rows evaluated on
those measures (:func:`evaluate`, one :class:`Finding` each), and ``report.md`` assembled from
the same blocks: :func:`header`, :func:`findings_section`, :func:`outcome_table`,
:func:`label_cells`, :func:`figure_section`, written by :func:`write_markdown`.

A finding that cannot be measured from the runs (a column the controller does not fill, no run
of that kind) has ``holds`` None and reads ``n/a``: it is never passed.
"""
from __future__ import annotations

import math
import os
import platform
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import aif_controller

from ..cosim.outputs import FAILED, OUTCOMES, write_atomic
from ..model.emotion import LABELS
from .batch import load_state
from .plot import FIGURES_DIR, load_batch

BRAKE_ACCEL = -1.0  # m/s^2: the ego brakes at an ego_accel at or below (or below) this; see brakes()
MAJORITY = 0.5  # "most of" in a paper's sense: more than (or at least) half the runs
#: the columns of the label cells (:func:`label_cells`)
LABEL_COLUMNS = list(LABELS) + ["most common sequence"]
#: a run's label is stable with at most this many changes (docs/emotion.md, Label stability)
STABLE_CHANGES = 2
#: the columns of :func:`stability_cells`
STABILITY_COLUMNS = ["label changes", "changes / min", f"≤ {STABLE_CHANGES} changes"]


# ------------------------------------------------------------------------------- per-run measures

def plan_rows(tr):
    """The planning steps of one run's trace ``tr``: without the row of the collision instant,
    which carries no controller columns."""
    return tr[tr.collision.fillna(0).astype(float) == 0] if "collision" in tr else tr


def first(rows, mask) -> tuple[float, int | None]:
    """``(time, position)`` of the first of ``rows`` where ``mask`` (a boolean per row, NaN as
    False) holds; ``(NaN, None)`` if it never does."""
    if hasattr(mask, "fillna"):
        mask = mask.fillna(False)
    idx = np.flatnonzero(np.asarray(mask, dtype=bool))
    return (float(rows.time.iloc[idx[0]]), int(idx[0])) if idx.size else (math.nan, None)


def brakes(accel, inclusive: bool):
    """Where the ego brakes: ``accel`` (m/s^2, an array or Series) at or below ``BRAKE_ACCEL``
    when ``inclusive``, strictly below it otherwise.

    The two papers word the threshold differently and the runs tell them apart: the emotion
    paper's criterion is ``ego_accel ≤ −1 m/s²`` (``docs/findings.md``), the collision-avoidance
    paper's brake response an acceleration *below* −1 m/s²
    (``docs/reproduction-collision-avoidance.md``), and the motor's limits give exactly −1.0 at
    some planning steps (lead-vehicle braking at 25 m/s, the stopped right-turn conflict). Each
    paper keeps its own wording, so each report's numbers are the paper's definition.
    """
    return accel <= BRAKE_ACCEL if inclusive else accel < BRAKE_ACCEL


def has(df, *columns: str) -> bool:
    """Each of ``columns`` is in ``df`` with at least one value."""
    return all(c in df.columns and df[c].notna().any() for c in columns)


def merge_repeats(labels) -> tuple[str, ...]:
    """``labels`` (an iterable of circumplex labels in time order) with consecutive repeats
    merged; a missing label (None, NaN, "") is skipped, so a change across it counts once."""
    seq = []
    for label in labels:
        if label is None or label != label or label == "":
            continue
        if not seq or seq[-1] != label:
            seq.append(str(label))
    return tuple(seq)


def label_sequence(rows) -> tuple[str, ...]:
    """The circumplex labels of ``rows`` in order, consecutive repeats merged; () without any."""
    return merge_repeats(rows.emotion) if has(rows, "emotion") else ()


def label_changes(labels, times) -> tuple[float, float]:
    """``(changes, changes per simulated minute)`` of one run's circumplex label
    (``docs/emotion.md``, Label stability).

    ``labels`` and ``times`` (s): the planning steps' labels and times, in time order. A change
    is a planning step whose label differs from the last label before it (:func:`merge_repeats`);
    the minutes are those from the first labelled step to the last. ``(NaN, NaN)`` without a
    label; the rate is NaN for a run labelled at a single instant.
    """
    labels, times = list(labels), np.asarray(times, dtype=float)
    present = np.array([not (lab is None or lab != lab or lab == "") for lab in labels], dtype=bool)
    if not present.any():
        return math.nan, math.nan
    changes = len(merge_repeats(labels)) - 1
    minutes = (times[present][-1] - times[present][0]) / 60.0
    return float(changes), changes / minutes if minutes > 0 else math.nan


def per_run(traces, summary, measure: Callable[..., dict]):
    """One row per run of ``summary`` with a trace: its summary columns and ``measure(trace)``
    (the trace's rows in time order -> {column: value}); no rows if there are no traces."""
    import pandas as pd  # the command line starts without pandas (0.3 s)

    rows = [{"run_id": run_id, **measure(tr.sort_values("time"))}
            for run_id, tr in traces.groupby("run_id", sort=False)]
    if not rows:
        return summary.iloc[0:0]
    return summary.merge(pd.DataFrame(rows), on="run_id", how="inner")


def scenarios_root() -> Path:
    """The ``scenarios/`` directory the papers' experiments run, beside the package in a checkout
    of the repository."""
    return Path(aif_controller.__file__).resolve().parents[1] / "scenarios"


def load_finished(out, batch=None):
    """The batch in ``out`` as a report reads it: ``(traces, summary, state, finished)``, with
    ``finished`` the summary rows of the runs that did not fail and ``traces`` theirs alone.
    ``batch``: :func:`~.plot.load_batch` of ``out``, if the caller has read it already."""
    traces, summary = load_batch(out) if batch is None else batch
    finished = summary[summary.outcome != FAILED]
    return traces[traces.run_id.isin(finished.run_id)], summary, load_state(out), finished


# ----------------------------------------------------------------------------- statistics

def median(values) -> float:
    """The median of the values that are not NaN; NaN if there are none."""
    v = values.dropna()
    return float(v.median()) if len(v) else math.nan


def median_n(df, column: str) -> tuple[float, int]:
    """``(median, n)`` of ``column`` over the runs of ``df`` that have it; ``(NaN, 0)`` if none
    (or no such column)."""
    if column not in df.columns:
        return math.nan, 0
    v = df[column].dropna()
    return median(v), len(v)


def share(df, mask_fn, column: str | None = None) -> tuple[float, int]:
    """``(share, n)``: the share of the runs of ``df`` for which ``mask_fn(df)`` holds, over the
    ``n`` runs with ``column`` (all runs if None); ``(NaN, 0)`` without any."""
    if column is not None:
        if column not in df.columns:
            return math.nan, 0
        df = df[df[column].notna()]
    if not len(df):
        return math.nan, 0
    return float(mask_fn(df).astype(bool).mean()), len(df)


def subsequence(seq, wanted) -> bool:
    """``wanted`` appear in ``seq`` in this order, not necessarily adjacent."""
    it = iter(seq)
    return all(any(label == w for label in it) for w in wanted)


# ------------------------------------------------------------------------------------- findings

@dataclass(frozen=True)
class Check:
    """One finding of a paper, as a row of its table of checks.

    ``scenario`` and ``variant`` say where in the table (``variant`` is text: a variant, "both",
    "gaps 0.5–1.5 s"); ``statement`` is the paper's, ``paper`` its number where it gives one.
    ``measure`` gets the runs the row selects, the scenario's runs of ``of_variant`` (all
    variants if None) and then those of ``runs`` ("all", "collision", "no_collision"), and
    returns ``(measured text, holds)``, ``holds`` None when it cannot be measured; with
    ``against`` it also gets the same variant's runs without a collision. ``criterion`` and
    ``measure`` are made together, from the same thresholds.
    """

    scenario: str
    variant: str
    statement: str
    criterion: str
    measure: Callable
    paper: str = ""
    of_variant: str | None = None
    runs: str = "all"
    against: bool = False

    def select(self, m):
        """The runs of the measures ``m`` that this row is measured on."""
        d = m[m.scenario == self.scenario]
        if self.of_variant is not None:
            d = d[d.variant == self.of_variant]
        if self.runs == "collision":
            d = d[d.outcome == "collision"]
        elif self.runs == "no_collision":
            d = d[d.outcome != "collision"]
        return d


@dataclass
class Finding:
    """A :class:`Check` evaluated: the measured text and whether it holds (None: n/a)."""

    scenario: str
    variant: str
    statement: str
    criterion: str
    measured: str
    holds: bool | None  # None: not measurable from these runs
    paper: str = ""

    @property
    def verdict(self) -> str:
        return verdict(self.holds)


def verdict(holds: bool | None) -> str:
    """A holds cell of a report: yes, **no**, or n/a where it cannot be measured (None)."""
    return "n/a" if holds is None else ("yes" if holds else "**no**")


def evaluate(checks: Iterable[Check], m) -> list[Finding]:
    """Each check on the run measures ``m``, in order; "no runs" (n/a) where it selects none."""
    out = []
    for check in checks:
        d = check.select(m) if len(m) else m
        if not len(d):
            measured, holds = "no runs", None
        elif check.against:
            others = m[(m.scenario == check.scenario) & (m.variant == check.of_variant)
                       & (m.outcome != "collision")]
            measured, holds = check.measure(d, others)
        else:
            measured, holds = check.measure(d)
        out.append(Finding(check.scenario, check.variant, check.statement, check.criterion,
                           measured, None if holds is None else bool(holds), paper=check.paper))
    return out


# -------------------------------------------------------------------------------------- text

def pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


def fmt(x, digits=2) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def sequence_text(seq, limit: int = 8) -> str:
    return " → ".join(seq[:limit]) + (f" → … ({len(seq)} in all)" if len(seq) > limit else "")


def _cell(value) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def table(header, rows) -> str:
    """A Markdown table; ``|`` in a cell is escaped, a line break becomes a space."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        if names:
            cpu = names[0]
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{cpu}, {cores} cores available, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def header(title: str, intro: str, summary, state: Mapping, runs: Mapping[str, int],
           command: str | None, wall_seconds: float | None, resumed: int) -> list[str]:
    """The report's title, its introduction and the list of how it was made: the command, the
    controller and overrides (``state``, the batch's), the runs (``runs``: a group's name -> its
    number of runs) and failures, the machine, the wall time and the runs' summed run time."""
    lines = [f"# {title}", "", intro, ""]
    if command:
        lines.append(f"- command: `{command}`")
    lines.append(f"- controller: `{state.get('controller', '?')}`; overrides: "
                 f"{', '.join(f'`{k}={v}`' for k, v in state.get('overrides', [])) or 'none'}")
    lines.append(f"- runs: {len(summary)} ({', '.join(f'{g}: {n}' for g, n in runs.items())}), "
                 f"{int((summary.outcome == FAILED).sum())} failed")
    lines.append(f"- machine: {machine()}")
    if wall_seconds is not None:
        text = f"- wall time: {wall_seconds:.0f} s ({wall_seconds / 60:.1f} min), runs, figures and report"
        if resumed:
            text += f"; {resumed} runs were already finished and not redone in this invocation"
        lines.append(text)
    if "wall_seconds" in summary and summary.wall_seconds.notna().any():
        lines.append(f"- run time (wall_seconds) summed over runs: {summary.wall_seconds.sum():.0f} s "
                     f"(median {summary.wall_seconds.median():.1f} s per run)")
    return lines


def findings_section(found: list[Finding], empty: str, with_paper: bool = False) -> list[str]:
    """"## The paper's findings": how many hold, and the table of ``found`` (with the paper's
    numbers in a column of their own if ``with_paper``); ``empty`` if there are none."""
    lines = ["## The paper's findings", ""]
    if not found:
        return lines + [empty, ""]
    held = sum(f.holds is True for f in found)
    failed = sum(f.holds is False for f in found)
    columns = ["scenario", "variant", "paper"] + (["paper's value"] if with_paper else [])
    rows = [[f.scenario, f.variant, f.statement] + ([f.paper] if with_paper else [])
            + [f.criterion, f.measured, f.verdict] for f in found]
    return lines + [f"{held} of {len(found)} hold, {failed} do not, {len(found) - held - failed} "
                    f"cannot be checked from these runs (n/a).", "",
                    table(columns + ["criterion", "measured", "holds"], rows), ""]


def outcome_table(summary) -> str:
    """The runs and outcomes (and failures) per scenario and variant, in the order of ``summary``."""
    rows = []
    for (scenario, variant), g in summary.groupby(["scenario", "variant"], sort=False):
        counts = g.outcome.value_counts()
        rows.append([scenario, variant, str(len(g))] + [str(int(counts.get(k, 0)))
                                                        for k in OUTCOMES + (FAILED,)])
    return table(["scenario", "variant", "runs"] + list(OUTCOMES) + [FAILED], rows)


def label_cells(labels) -> list[str]:
    """The cells of :data:`LABEL_COLUMNS` for a group of runs: the share of runs that visit each
    label at least once, and the most common sequence (``labels``: each run's
    :func:`label_sequence`) with how many runs share it."""
    visits = [pct(float(labels.map(lambda seq, lab=lab: lab in seq).mean())) for lab in LABELS]
    common, count = Counter(sequence_text(seq) for seq in labels).most_common(1)[0]
    return visits + [f"{common} ({count}/{len(labels)})"]


def stability_cells(runs) -> list[str]:
    """The cells of :data:`STABILITY_COLUMNS` for a group of runs (measures with
    ``label_changes`` and ``label_changes_per_min``, :func:`label_changes`): the medians over the
    runs with a label, and the share of those with at most ``STABLE_CHANGES`` changes."""
    if "label_changes" not in runs or not runs.label_changes.notna().any():
        return ["", "", ""]
    changes = runs.label_changes.dropna()
    return [fmt(median(changes), 1), fmt(median(runs.label_changes_per_min), 1),
            pct(float((changes <= STABLE_CHANGES).mean()))]


def figure_section(out: Path) -> list[str]:
    """"## Figures": every PNG in ``out/figures/``, by name; nothing if there are none."""
    figures = sorted((out / FIGURES_DIR).glob("*.png"))
    if not figures:
        return []
    lines = ["## Figures", ""]
    for fig in figures:
        lines += [f"![{fig.stem}]({FIGURES_DIR}/{fig.name})", ""]
    return lines


def write_markdown(out: Path, lines: list[str]) -> Path:
    """Write ``out/report.md`` (atomically) from its lines; returns its path."""
    path = out / "report.md"
    write_atomic(path, ("\n".join(lines).rstrip() + "\n").encode("utf-8"))
    return path
