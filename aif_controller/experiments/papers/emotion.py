"""The emotion paper's experiment, its findings and its report: ``aif-sumo reproduce`` (``--paper
emotion``, the default).

:func:`reproduce` runs both scenarios of the paper, each variant with seeds ``0 .. runs/2 - 1``,
draws the figures and writes ``report.md`` (:func:`write_report`): outcome counts per variant,
the distribution of the first replan time, the times of peak arousal and minimum valence, the
circumplex labels visited, and every finding of the paper (``docs/findings.md``) as a row of
:func:`checks` with the paper's statement, the criterion it is checked by, the measured
number(s) and whether it holds. Everything in it is computed from the run outputs
(:mod:`..findings`); a finding whose data is missing (a column the controller does not fill, no
run of that kind) is marked ``n/a``, never passed. It prints the wall time and writes it into the
report.

Criteria (the constants below, written next to each row of the report):

- a time "near" the paper's is within ``TIME_TOLERANCE`` of it, compared with the median over runs;
- arousal has "risen" once ``arousal_norm`` reaches ``AROUSAL_ONSET``, and has "fallen" when its
  last value is below ``FALL_FRACTION`` of the run's peak;
- valence has "fallen" when ``emotion_x = tanh(V / V_scale)`` reaches ``-VALENCE_VISIBLE`` and
  "turned positive" at ``+VALENCE_VISIBLE``; it has "recovered" when its last value is at least
  half-way back from the run's minimum to 0; "neutral" is ``|emotion_x| <= VALENCE_VISIBLE``;
- the ego "brakes" at the first planning step with ``ego_accel <= BRAKE_ACCEL``
  (:func:`~..findings.brakes`, inclusive), "swerves left" when it moves ``SWERVE`` to the left of
  its starting line, and shows "no evasive policy" when it stays within ``LANE_KEEP`` of that
  line and within ``SPEED_KEEP`` of its start speed;
- "most" runs means at least ``MOST``, "some" at least one, a label sequence "passes through"
  labels when they appear in that order (not necessarily adjacent) in at least ``MAJORITY`` of
  the runs.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from ...errors import UserError
from ...model.params import DriverParams
from ..batch import is_finished, load_state, plan_runs, run_batch
from ..findings import (BRAKE_ACCEL, LABEL_COLUMNS, MAJORITY, STABILITY_COLUMNS, STABLE_CHANGES,
                        Check, Finding, brakes, evaluate, figure_section, findings_section, first,
                        fmt, has, header, label_cells, label_changes, label_sequence,
                        load_finished, median_n, outcome_table, pct, per_run, plan_rows,
                        scenarios_root, share, stability_cells, subsequence, table,
                        write_markdown)
from ..plot import load_batch, start_plots

PAPER = "emotion"
TIME_TOLERANCE = 1.0  # s
AROUSAL_ONSET = 0.1  # arousal_norm
AROUSAL_NEGLIGIBLE = 0.05  # arousal_norm (p_collision below about 0.6 %)
COLLISION_NEGLIGIBLE = 0.01  # fraction of |g_C|
FALL_FRACTION = 0.5
VALENCE_VISIBLE = 0.25  # emotion_x
SWERVE = 1.0  # m
LANE_KEEP = 0.5  # m
SPEED_KEEP = 1.0  # m/s
MOST = 0.8
CALM_ROWS = 0.9
PAPER_SCENARIOS = ("lateral_incursion", "intersection")
PAPER_VARIANTS = ("compliant", "noncompliant")


# --------------------------------------------------------------------------- per-run measures

def _reach_time(xy: np.ndarray, times: np.ndarray, point: np.ndarray, within: float) -> float:
    d = np.hypot(xy[:, 0] - point[0], xy[:, 1] - point[1])
    hit = np.nonzero(d <= within)[0]
    return float(times[hit[0]]) if hit.size else math.inf


def _passes_first(tr, reach: float = 2.5, extend: float = 50.0) -> float:
    """1.0 if the ego reaches the crossing point of the two paths before the other vehicle, 0.0 if
    the other does; NaN if the paths do not cross or neither vehicle reaches the crossing.

    The crossing point is where the paths meet, each path extended by ``extend`` m along its last
    heading (a vehicle that gave way and stopped short still defines the crossing). A vehicle
    reaches it when its centre comes within ``reach`` m (a planning step at 10 m/s is 2 m).
    """
    import shapely  # the command line starts without it

    sub = tr[tr.other_x.notna()]
    if len(sub) < 2:
        return math.nan

    def path(x, y, heading):
        xy = np.column_stack([x, y]).astype(float)
        end = xy[-1] + extend * np.array([math.cos(heading.iloc[-1]), math.sin(heading.iloc[-1])])
        return xy, shapely.LineString(np.vstack([xy, end]))

    ego_xy, ego_line = path(tr.ego_x, tr.ego_y, tr.ego_heading)
    other_xy, other_line = path(sub.other_x, sub.other_y, sub.other_heading)
    crossing = ego_line.intersection(other_line)
    if crossing.is_empty:
        return math.nan
    points = [g for g in getattr(crossing, "geoms", [crossing]) if g.geom_type == "Point"]
    if not points:
        return math.nan
    point = min(points, key=ego_line.project)
    p = np.array([point.x, point.y])
    t_ego = _reach_time(ego_xy, tr.time.to_numpy(), p, reach)
    t_other = _reach_time(other_xy, sub.time.to_numpy(), p, reach)
    if math.isinf(t_ego) and math.isinf(t_other):
        return math.nan
    return float(t_ego < t_other)


def run_measures(traces, summary):
    """One row per finished run: the summary's columns and :func:`trace_measures` of its trace."""
    return per_run(traces, summary, trace_measures)


def trace_measures(tr) -> dict:
    """The measures of one run's trace ``tr`` (rows in time order) that the checks read."""
    plan = plan_rows(tr)
    plan = plan if len(plan) else tr  # a run that collided before its first step: its one row
    m = {}
    x0, y0, th0 = tr.ego_x.iloc[0], tr.ego_y.iloc[0], tr.ego_heading.iloc[0]
    lateral = -(tr.ego_x - x0) * math.sin(th0) + (tr.ego_y - y0) * math.cos(th0)
    v0 = float(tr.ego_speed.iloc[0])
    m.update(v0=v0, min_speed=float(tr.ego_speed.min()), max_left=float(lateral.max()),
             max_abs_lateral=float(lateral.abs().max()),
             brake_time=first(plan, brakes(plan.ego_accel, inclusive=True))[0],
             ego_first=_passes_first(tr))
    if has(plan, "arousal_norm"):
        a = plan.arousal_norm
        peak = float(a.max())
        m.update(peak_arousal=peak, peak_arousal_time=float(plan.time[a.idxmax()]),
                 arousal_onset=first(plan, a >= AROUSAL_ONSET)[0],
                 last_arousal=float(a.dropna().iloc[-1]),
                 arousal_fell=float(a.dropna().iloc[-1] < FALL_FRACTION * peak) if peak > 0 else math.nan)
    if has(plan, "valence"):
        v = plan.valence
        vmin, vlast = float(v.min()), float(v.dropna().iloc[-1])
        m.update(min_valence_time=float(plan.time[v.idxmin()]),
                 max_valence_time=float(plan.time[v.idxmax()]), max_valence=float(v.max()),
                 last_valence=vlast,
                 valence_recovery=(vlast - vmin) / abs(vmin) if vmin < 0 else math.nan)
    if has(plan, "emotion_x"):
        ex = plan.emotion_x
        m.update(min_emotion_x=float(ex.min()), max_emotion_x=float(ex.max()),
                 valence_fall_time=first(plan, ex <= -VALENCE_VISIBLE)[0],
                 neutral_rows=float((ex.dropna().abs() <= VALENCE_VISIBLE).mean()))
    if has(plan, "replanned"):
        fired = plan.time[plan.replanned.fillna(0).astype(float) > 0]
        m["second_replan_time"] = float(fired.iloc[1]) if len(fired) > 1 else math.nan
    if has(plan, "g_prag_collision"):
        m["max_abs_g_collision"] = float(plan.g_prag_collision.abs().max())
    if has(plan, "emotion"):
        m["calm_rows"] = float((plan.emotion.dropna() == "calm").mean())
    m["labels"] = label_sequence(plan)
    if has(plan, "emotion"):
        m["label_changes"], m["label_changes_per_min"] = label_changes(plan.emotion, plan.time)
    return m


# ----------------------------------------------------------------------------------- findings

def _near(df, column, target, what) -> tuple[str, bool | None]:
    med, n = median_n(df, column)
    if n == 0:
        return f"no {what} in any run", None if column not in df.columns else False
    return f"median {med:.2f} s (n={n} of {len(df)})", abs(med - target) <= TIME_TOLERANCE


def _tol() -> str:
    return f"± {TIME_TOLERANCE:g} s"


def near(desc: str, column: str, target: float, what: str, guard: str | None = None,
         missing: str = "no arousal data"):
    """``(criterion, measure)``: the median of ``column`` over runs within TIME_TOLERANCE of the
    paper's ``target``; n/a (``missing``) when the runs lack the ``guard`` column."""
    def measure(d):
        if guard is not None and not has(d, guard):
            return missing, None
        return _near(d, column, target, what)
    return f"{desc} {target:g} {_tol()}", measure


def fraction(criterion: str, mask, column: str, threshold: float, what: str):
    """``(criterion, measure)``: at least ``threshold`` of the runs with ``column`` pass ``mask``."""
    def measure(d):
        if not has(d, column):
            return f"no {column} data", None
        f, n = share(d, mask, column)
        return f"{pct(f)} of {n} runs {what}", f >= threshold
    return criterion, measure


def collisions(criterion: str, ok):
    """``(criterion, measure)``: the number of collision runs satisfies ``ok(count, runs)``."""
    def measure(d):
        k = int((d.outcome == "collision").sum())
        return f"{k} of {len(d)} runs collided", bool(ok(k, len(d)))
    return criterion, measure


def rise_peak_fall(target: float):
    def measure(d):
        if not has(d, "peak_arousal"):
            return "no arousal data", None
        rose, n = share(d, lambda x: x.peak_arousal >= AROUSAL_ONSET, "peak_arousal")
        med, _ = median_n(d, "peak_arousal_time")
        fell, _ = share(d, lambda x: x.arousal_fell > 0, "arousal_fell")
        text = (f"rises in {pct(rose)}; median peak at {med:.2f} s; falls after in {pct(fell)} "
                f"(n={n})")
        return text, bool(rose >= MOST and abs(med - target) <= TIME_TOLERANCE and fell >= MOST)
    return (f"≥ {MOST:.0%} of runs reach arousal_norm ≥ {AROUSAL_ONSET:g}; median peak time "
            f"{target:g} {_tol()}; ≥ {MOST:.0%} end below {FALL_FRACTION:g} × their peak"), measure


def turns_positive(target: float):
    def measure(d):
        if not has(d, "max_emotion_x"):
            return "no valence data", None
        pos, n = share(d, lambda x: x.max_emotion_x >= VALENCE_VISIBLE, "max_emotion_x")
        med, _ = median_n(d, "max_valence_time")
        return (f"positive in {pct(pos)} of {n} runs; median time of max valence {med:.2f} s",
                bool(pos >= MOST and abs(med - target) <= TIME_TOLERANCE))
    return (f"≥ {MOST:.0%} of runs reach emotion_x ≥ {VALENCE_VISIBLE:g}; median time of max "
            f"valence {target:g} {_tol()}"), measure


def second_replan(target: float):
    def measure(d):
        if not has(d, "n_replans"):
            return "no replan data", None
        two, n = share(d, lambda x: x.n_replans >= 2, "n_replans")
        med, k = median_n(d, "second_replan_time")
        if k == 0:
            return f"a second replan in {pct(two)} of {n} runs", False
        return (f"a second replan in {pct(two)} of {n} runs, median at {med:.2f} s",
                bool(two >= MAJORITY and abs(med - target) <= TIME_TOLERANCE))
    return (f"≥ {MAJORITY:.0%} of runs replan twice; median second replan {target:g} {_tol()}",
            measure)


def recovers():
    def measure(d):
        if not has(d, "arousal_fell", "valence_recovery"):
            return "no emotion data", None
        ok = d[d.outcome != "collision"]
        if not len(ok):
            return f"no run without a collision ({len(d)} of {len(d)} collided)", False
        f, n = share(ok, lambda x: (x.arousal_fell > 0) & (x.valence_recovery >= 0.5),
                         "valence_recovery")
        return f"{pct(f)} of {n} runs without a collision", bool(f >= MOST)
    return (f"≥ {MOST:.0%} of the runs without a collision end with arousal below "
            f"{FALL_FRACTION:g} × peak and valence at least half-way back from its minimum to 0"), measure


def passes(criterion: str, labels):
    def measure(d):
        if not has(d, "peak_arousal") or not d.labels.map(len).any():
            return "no label data", None
        f = float(d.labels.map(lambda s: subsequence(s, labels)).mean())
        return f"{pct(f)} of {len(d)} runs", f >= MAJORITY
    return criterion, measure


def compliance_compared():
    def measure(d):
        c, n = d[d.variant == "compliant"], d[d.variant == "noncompliant"]
        if not len(c) or not len(n):
            return "needs both variants", None
        if not (has(c, "min_valence", "max_arousal") and has(n, "min_valence", "max_arousal")):
            return "no emotion data", None
        cv, nv = c.min_valence.median(), n.min_valence.median()
        ca, na = c.max_arousal.median(), n.max_arousal.median()
        return (f"median min valence {nv:.4g} vs {cv:.4g}; median max arousal {na:.3g} vs {ca:.3g}",
                bool(nv < cv and na > ca))
    return ("medians over runs (summary min_valence, max_arousal): non-compliant < compliant and "
            "non-compliant > compliant"), measure


def negligible():
    g_c = abs(DriverParams().g_collision)

    def measure(d):
        if not has(d, "peak_arousal", "max_abs_g_collision"):
            return "no arousal / g_prag_collision data", None
        a95 = float(d.peak_arousal.quantile(0.95))
        g95 = float(d.max_abs_g_collision.quantile(0.95))
        return (f"95th percentile of run max: arousal_norm {a95:.3g}, |g_prag_collision| {g95:.3g}",
                bool(a95 < AROUSAL_NEGLIGIBLE and g95 < COLLISION_NEGLIGIBLE * g_c))
    return (f"95th percentile over runs of the run's max arousal_norm < {AROUSAL_NEGLIGIBLE:g} and "
            f"of max |g_prag_collision| < {COLLISION_NEGLIGIBLE:g} × |g_C| = "
            f"{COLLISION_NEGLIGIBLE * g_c:g}"), measure


def median_share(criterion: str, column: str, what: str, missing: str, extra=None):
    """``(criterion, measure)``: the median over runs of a per-run share reaches CALM_ROWS."""
    def measure(d):
        if not has(d, column):
            return missing, None
        med = median_n(d, column)[0]
        text = f"median {pct(med)} of steps{what}" + (extra(d) if extra else "")
        return text, bool(med >= CALM_ROWS)
    return criterion, measure


def onsets(target: float):
    def measure(d):
        if not has(d, "peak_arousal", "min_emotion_x"):
            return "no emotion data", None
        a, na = median_n(d, "arousal_onset")
        v, nv = median_n(d, "valence_fall_time")
        ok = (na > 0 and nv > 0 and abs(a - target) <= TIME_TOLERANCE
              and abs(v - target) <= TIME_TOLERANCE)
        return (f"median arousal onset {fmt(a) or 'none'} s (n={na}), median valence fall "
                f"{fmt(v) or 'none'} s (n={nv})", bool(ok))
    return (f"median first time of arousal_norm ≥ {AROUSAL_ONSET:g} and of emotion_x ≤ "
            f"−{VALENCE_VISIBLE:g}: both {target:g} {_tol()}"), measure


def later_and_less():
    def measure(d, others):
        if not has(d, "valence_recovery") or not has(others, "valence_recovery"):
            return "needs valence data of runs with and without a collision", None
        rc, ro = d.valence_recovery.median(), others.valence_recovery.median()
        return (f"median recovery {rc:.2f} (collision) vs {ro:.2f} (no collision) of the minimum",
                bool(rc < ro))
    return ("median recovery (last valence − min) / |min| of collision runs < that of the other "
            "runs (a run ends at its collision, so 'later' is not observable)"), measure



def _row(scenario: str, variant: str, runs: str, statement: str, check: tuple,
         against: bool = False) -> Check:
    """A row of :func:`checks`: ``check`` is a builder's ``(criterion, measure)``; the runs are
    the scenario's of ``variant`` ("both": compliant and non-compliant) and of ``runs``."""
    criterion, measure = check
    return Check(scenario, variant, statement, criterion, measure,
                 of_variant=None if variant == "both" else variant, runs=runs, against=against)


def checks() -> list[Check]:
    """Every finding of ``docs/findings.md`` the report checks, in the order of its table.

    Over 80 lines because it is the table itself, one row per finding, written as data."""
    LI, IS, C, N = "lateral_incursion", "intersection", "compliant", "noncompliant"
    brake = f"median first time of ego_accel ≤ {BRAKE_ACCEL:g} m/s²,"
    rows = [
        _row(LI, C, "all", "no collision", collisions("0 collisions", lambda k, n: k == 0)),
        _row(LI, C, "all", "arousal rises as the vehicles approach (peak near 1.4 s), then falls",
              rise_peak_fall(1.4)),
        _row(LI, C, "all", "valence turns positive (peak near 4.2 s)", turns_positive(4.2)),
        _row(LI, C, "all", "no evasive policy", fraction(
            f"≥ {MOST:.0%} of runs stay within {LANE_KEEP:g} m of the start line and "
            f"{SPEED_KEEP:g} m/s of the start speed",
            lambda x: (x.max_abs_lateral < LANE_KEEP) & (x.min_speed >= x.v0 - SPEED_KEEP),
            "max_abs_lateral", MOST, "keep lane and speed")),
        _row(LI, N, "all", "arousal rises from the incursion on (about 0.8 s)", near(
            f"median first time of arousal_norm ≥ {AROUSAL_ONSET:g}:", "arousal_onset", 0.8,
            "arousal onset", guard="peak_arousal")),
        _row(LI, N, "all", "valence falls", fraction(
            f"≥ {MOST:.0%} of runs reach emotion_x ≤ −{VALENCE_VISIBLE:g}",
            lambda x: x.min_emotion_x <= -VALENCE_VISIBLE, "min_emotion_x", MOST, "fall")),
        _row(LI, N, "all", "the ego replans near 3.4 s", near(
            "median first_replan_time", "first_replan_time", 3.4, "replan", guard="n_replans",
            missing="no replan data")),
        _row(LI, N, "all", "it brakes and swerves left", fraction(
            f"≥ {MOST:.0%} of runs slow by ≥ {SPEED_KEEP:g} m/s and move ≥ {SWERVE:g} m left",
            lambda x: (x.min_speed <= x.v0 - SPEED_KEEP) & (x.max_left >= SWERVE), "min_speed",
            MOST, "brake and swerve left")),
        _row(LI, N, "all", "arousal peaks near 3.8 s", near(
            "median time of peak arousal_norm", "peak_arousal_time", 3.8, "arousal",
            guard="peak_arousal")),
        _row(LI, N, "all", "a second replan near 4.6 s", second_replan(4.6)),
        _row(LI, N, "all", "afterwards arousal falls and valence recovers", recovers()),
        _row(LI, N, "all", "circumplex: angry, then relaxed", passes(
            f"≥ {MAJORITY:.0%} of runs visit angry and later relaxed", ("angry", "relaxed"))),
    ]
    rows += [_row(s, "both", "all", "non-compliant runs reach a lower minimum valence and a "
                   "higher maximum arousal than compliant runs", compliance_compared())
             for s in PAPER_SCENARIOS]
    rows += [
        _row(IS, C, "all", "arousal and the collision part of the pragmatic value stay negligible",
              negligible()),
        _row(IS, C, "all", "valence stays neutral", median_share(
            f"median over runs of the fraction of steps with |emotion_x| ≤ {VALENCE_VISIBLE:g} is "
            f"≥ {CALM_ROWS:.0%}", "neutral_rows", "", "no valence data")),
        _row(IS, C, "all", "the ego passes first", fraction(
            f"≥ {MOST:.0%} of runs: no collision and the ego reaches the crossing of the paths first",
            lambda x: (x.ego_first > 0) & (x.outcome != "collision"), "ego_first", MOST,
            "ego first")),
        _row(IS, C, "all", "the label stays calm", median_share(
            f"median over runs of the fraction of steps labelled calm is ≥ {CALM_ROWS:.0%}",
            "calm_rows", " calm", "no label data",
            extra=lambda d: f"; {pct(float((d.calm_rows >= 1.0).mean()))} of runs calm throughout")),
        _row(IS, N, "all", "after about 3 s arousal rises and valence falls", onsets(3.0)),
        _row(IS, N, "no_collision", "near 5 s the ego brakes", near(
            f"{brake} runs without a collision:", "brake_time", 5.0, "braking")),
        _row(IS, N, "no_collision", "the ego gives up its priority", fraction(
            f"≥ {MAJORITY:.0%} of runs without a collision: the other vehicle reaches the crossing "
            f"of the paths first", lambda x: x.ego_first == 0, "ego_first", MAJORITY, "yield")),
        _row(IS, N, "no_collision", "then arousal drops and valence rises", fraction(
            f"≥ {MOST:.0%} of runs without a collision end with arousal below {FALL_FRACTION:g} × "
            f"peak and valence at least half-way back from its minimum to 0",
            lambda x: (x.arousal_fell > 0) & (x.valence_recovery >= 0.5), "valence_recovery",
            MOST, "recover")),
        _row(IS, N, "all", "some runs end in a collision", collisions(
            "at least one collision, and not every run", lambda k, n: 0 < k < n)),
        _row(IS, N, "collision", "with a collision: braking near 5.2 s", near(
            f"{brake} collision runs:", "brake_time", 5.2, "braking")),
        _row(IS, N, "collision", "with a collision: arousal falls before the impact (the "
              "collision has become certain)", fraction(
                  f"≥ {MAJORITY:.0%} of collision runs: arousal at the last planning step below "
                  f"{FALL_FRACTION:g} × the run's peak", lambda x: x.arousal_fell > 0,
                  "arousal_fell", MAJORITY, "fall")),
        _row(IS, N, "collision", "with a collision: valence recovers later and less",
              later_and_less(), against=True),
        _row(IS, N, "no_collision", "circumplex: angry → sad → relaxed", passes(
            f"≥ {MAJORITY:.0%} of runs without a collision visit angry, sad and relaxed in this "
            f"order", ("angry", "sad", "relaxed"))),
        _row(IS, N, "collision", "with a collision: sad → depressed", passes(
            f"≥ {MAJORITY:.0%} of collision runs visit sad then depressed", ("sad", "depressed"))),
    ]
    return rows



def findings(m) -> list[Finding]:
    """Each finding of ``docs/findings.md`` checked on the run measures ``m`` (see
    :func:`run_measures`): one :class:`~..findings.Finding` per row of :func:`checks`, in its
    order."""
    return evaluate(checks(), m)


# ------------------------------------------------------------------------------------- report

def _quantile_row(values):
    v = values.dropna()
    if not len(v):
        return ["0"] + [""] * 6
    q = v.quantile([0.1, 0.25, 0.5, 0.75, 0.9])
    return [str(len(v)), fmt(v.mean())] + [fmt(q[p]) for p in (0.1, 0.25, 0.5, 0.75, 0.9)]


_QUANTILES = ["n", "mean", "q10", "q25", "median", "q75", "q90"]


def measure_batch(out, batch=None):
    """What :func:`write_report` computes from the batch in ``out`` before it writes a line:
    ``(summary, state, finished, measures)``, the last :func:`run_measures` of the finished runs.
    ``batch``: :func:`~..plot.load_batch` of ``out``, if the caller has read it already."""
    traces, summary, state, finished = load_finished(out, batch)
    return summary, state, finished, run_measures(traces, finished)


def write_report(out, wall_seconds: float | None = None, command: str | None = None,
                 resumed: int = 0, measured=None) -> Path:
    """Write ``out/report.md`` from the batch in ``out``; returns its path.

    ``measured``: :func:`measure_batch` of ``out``, if the caller has it already."""
    out = Path(out)
    summary, state, finished, m = measure_batch(out) if measured is None else measured
    runs = {f"{s}/{v}": n for (s, v), n in summary.groupby(["scenario", "variant"]).size().items()}
    lines = header("Reproduction report", "Generated by `aif-sumo` from the run outputs in this "
                   "directory (`summary.csv`, `traces.csv`); every number below is measured from "
                   "them.", summary, state, runs, command, wall_seconds, resumed)
    lines += ["", "## Outcomes", "", outcome_table(summary), "",
              "`avoided`: a conflict (constant-velocity extrapolation overlapping within 3 s) "
              "without a collision; `no_conflict`: neither.", ""]
    lines += (_replan_section(finished) + _times_section(m) + _labels_section(m)
              + _stability_section(m))
    found = [f for f in (findings(m) if len(m) else []) if f.scenario in set(finished.scenario)]
    lines += findings_section(found, "None of the paper's scenarios (lateral_incursion, "
                                     "intersection) is in this batch.")
    return write_markdown(out, lines + figure_section(out))


def _replan_section(finished) -> list[str]:
    """The distribution of the first replan time per scenario and variant, and the replans."""
    rows = [[s, v] + _quantile_row(g.first_replan_time)
            for (s, v), g in finished.groupby(["scenario", "variant"], sort=False)]
    return ["## First replan time (s)", "", table(["scenario", "variant"] + _QUANTILES, rows), "",
            "n: runs that replanned at least once. Replans per run: " +
            "; ".join(f"{s}/{v} median {fmt(g.n_replans.median(), 0) or 'n/a'}"
                      for (s, v), g in finished.groupby(["scenario", "variant"], sort=False)), ""]


def _times_section(m) -> list[str]:
    """The distributions of the times of peak arousal and minimum valence per group of runs."""
    lines = ["## Times of peak arousal and minimum valence (s)", ""]
    rows = []
    if len(m):
        for (s, v, o), g in m.groupby(["scenario", "variant", "outcome"], sort=False):
            for column, what in (("peak_arousal_time", "peak arousal"), ("min_valence_time", "min valence")):
                if column in g:
                    rows.append([s, f"{v} · {o}", what] + _quantile_row(g[column]))
    if rows:
        return lines + [table(["scenario", "runs", "time of"] + _QUANTILES, rows), ""]
    return lines + ["No arousal or valence in the traces (the controller does not compute them).", ""]


def _labels_section(m) -> list[str]:
    """The circumplex labels each group of runs visits (:func:`~..findings.label_cells`)."""
    lines = ["## Circumplex labels visited", ""]
    if not (len(m) and m.labels.map(len).any()):
        return lines + ["No emotion labels in the traces (the controller does not compute them).", ""]
    rows = [[s, f"{v} · {o}", str(len(g))] + label_cells(g.labels)
            for (s, v, o), g in m.groupby(["scenario", "variant", "outcome"], sort=False)]
    return lines + ["Fraction of runs that visit each label at least once, and the most common "
                    "sequence of labels (consecutive repeats merged).", "",
                    table(["scenario", "runs", "n"] + LABEL_COLUMNS, rows), ""]


def _stability_section(m) -> list[str]:
    """How often each scenario and variant's label changes (``docs/emotion.md``, Label
    stability): in the compliant runs, where nothing happens that calls for a new emotion, few
    changes are the target."""
    lines = ["## Label stability", ""]
    if not (len(m) and "label_changes" in m and m.label_changes.notna().any()):
        return lines + ["No emotion labels in the traces (the controller does not compute them).", ""]
    rows = [[s, v, str(int(g.label_changes.notna().sum()))] + stability_cells(g)
            for (s, v), g in m.groupby(["scenario", "variant"], sort=False)]
    return lines + ["Changes of the circumplex label per run and per simulated minute (medians "
                    f"over runs) and the share of runs with at most {STABLE_CHANGES} changes.", "",
                    table(["scenario", "variant", "n"] + STABILITY_COLUMNS, rows), ""]


# -------------------------------------------------------------------------------- experiment

def paper_scenarios() -> list[Path]:
    """The four sumocfgs of the paper's experiment, from the ``scenarios/`` beside the package."""
    root = scenarios_root()
    cfgs = [root / s / f"{v}.sumocfg" for s in PAPER_SCENARIOS for v in PAPER_VARIANTS]
    missing = [str(c) for c in cfgs if not c.is_file()]
    if missing:
        raise UserError(f"reproduce: the paper's scenarios are missing ({', '.join(missing)}); "
                        f"run from a checkout of the repository, whose scenarios/ directory sits "
                        f"beside the aif_controller package")
    return cfgs


def reproduce(out, runs: int = 128, jobs: int | None = None, controller: str = "active_inference",
              overrides=(), executor: str = "local", scheduler: str | None = None,
              save_predictions: bool = True, progress: bool = True, command: str | None = None):
    """The paper's experiment: ``runs`` per scenario (half compliant), figures, report.

    Returns ``(report_path, wall_seconds)``.
    """
    t0 = time.perf_counter()
    if runs < 2 or runs % 2:
        raise UserError(f"--runs {runs}: needs an even number ≥ 2 (half compliant, half non-compliant)")
    cfgs = paper_scenarios()
    other = load_state(Path(out)).get("paper")
    if other not in (None, PAPER):
        raise UserError(f"{out}: holds the runs of reproduce --paper {other}; resuming would mix "
                        f"them. Use another --out directory")
    overrides = list(overrides)
    if save_predictions:
        overrides.append(("save_predictions", "true", "reproduce"))
    out = Path(out)
    resumed = sum(is_finished(s) for s in plan_runs(cfgs, runs // 2, out, controller, None, overrides))
    jobs = jobs or os.cpu_count() or 1
    run_batch(cfgs, runs // 2, jobs, out, controller=controller,
              overrides=overrides, executor=executor, scheduler=scheduler, progress=progress,
              kind="reproduction")
    batch = load_batch(out)
    drawing = start_plots(out, jobs, batch)  # in other processes, while this one measures the runs
    try:
        measured = measure_batch(out, batch)
    except BaseException:
        drawing.cancel()
        raise
    drawing.wait()
    wall = time.perf_counter() - t0
    path = write_report(out, wall_seconds=wall, command=command, resumed=resumed, measured=measured)
    return path, time.perf_counter() - t0
