"""The reproduction report (``DIR/report.md``) and ``aif-sumo reproduce``.

:func:`write_report` reads a batch directory's ``summary.csv`` and ``traces.csv`` and writes
``report.md``: outcome counts per variant, the distribution of the first replan time, the times of
peak arousal and minimum valence, the circumplex labels visited, and every finding of the paper
(``docs/findings.md``) as a row with the paper's statement, the criterion it is checked by, the measured
number(s) and whether it holds. Everything in it is computed from the run outputs; a finding
whose data is missing (a column the controller does not fill, no run of that kind) is marked
``n/a``, never passed.

Criteria (the constants below, written next to each row of the report):

- a time "near" the paper's is within ``TIME_TOLERANCE`` of it, compared with the median over runs;
- arousal has "risen" once ``arousal_norm`` reaches ``AROUSAL_ONSET``, and has "fallen" when its
  last value is below ``FALL_FRACTION`` of the run's peak;
- valence has "fallen" when ``emotion_x = tanh(V / V_scale)`` reaches ``-VALENCE_VISIBLE`` and
  "turned positive" at ``+VALENCE_VISIBLE``; it has "recovered" when its last value is at least
  half-way back from the run's minimum to 0; "neutral" is ``|emotion_x| <= VALENCE_VISIBLE``;
- the ego "brakes" at the first planning step with ``ego_accel <= BRAKE_ACCEL``, "swerves left"
  when it moves ``SWERVE`` to the left of its starting line, and shows "no evasive policy" when it
  stays within ``LANE_KEEP`` of that line and within ``SPEED_KEEP`` of its start speed;
- "most" runs means at least ``MOST``, "some" at least one, a label sequence "passes through"
  labels when they appear in that order (not necessarily adjacent) in at least ``MAJORITY`` of
  the runs.

``aif-sumo reproduce --out DIR``: both scenarios of the paper, each variant with seeds
``0 .. runs/2 - 1``, then the figures and the report; it prints the wall time and writes it into
the report.
"""
from __future__ import annotations

import math
import os
import platform
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cosim.outputs import write_atomic
from ..errors import UserError
from ..model.emotion import LABELS

TIME_TOLERANCE = 1.0  # s
AROUSAL_ONSET = 0.1  # arousal_norm
AROUSAL_NEGLIGIBLE = 0.05  # arousal_norm (p_collision below about 0.6 %)
COLLISION_NEGLIGIBLE = 0.01  # fraction of |g_C|
FALL_FRACTION = 0.5
VALENCE_VISIBLE = 0.25  # emotion_x
BRAKE_ACCEL = -1.0  # m/s^2
SWERVE = 1.0  # m
LANE_KEEP = 0.5  # m
SPEED_KEEP = 1.0  # m/s
MOST = 0.8
MAJORITY = 0.5
CALM_ROWS = 0.9
PAPER_SCENARIOS = ("lateral_incursion", "intersection")
PAPER_VARIANTS = ("compliant", "noncompliant")
OUTCOMES = ("collision", "avoided", "no_conflict")


# --------------------------------------------------------------------------- per-run measures

def _first_time(tr, mask) -> float:
    hit = tr.time[mask.fillna(False).astype(bool)]
    return float(hit.iloc[0]) if len(hit) else math.nan


def _has(tr, column) -> bool:
    return column in tr.columns and tr[column].notna().any()


def _label_sequence(tr) -> tuple[str, ...]:
    if not _has(tr, "emotion"):
        return ()
    seq = []
    for label in tr.emotion.dropna():
        if not seq or seq[-1] != label:
            seq.append(str(label))
    return tuple(seq)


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
    import shapely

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
    """One row per finished run: the summary's columns and the measures computed from its trace."""
    import pandas as pd

    rows = []
    for run_id, tr in traces.groupby("run_id", sort=False):
        tr = tr.sort_values("time")
        plan = tr[tr.collision.fillna(0).astype(float) == 0] if "collision" in tr else tr
        plan = plan if len(plan) else tr
        m = {"run_id": run_id}
        x0, y0, th0 = tr.ego_x.iloc[0], tr.ego_y.iloc[0], tr.ego_heading.iloc[0]
        lateral = -(tr.ego_x - x0) * math.sin(th0) + (tr.ego_y - y0) * math.cos(th0)
        v0 = float(tr.ego_speed.iloc[0])
        m.update(v0=v0, min_speed=float(tr.ego_speed.min()), max_left=float(lateral.max()),
                 max_abs_lateral=float(lateral.abs().max()),
                 brake_time=_first_time(plan, plan.ego_accel <= BRAKE_ACCEL),
                 ego_first=_passes_first(tr))
        if _has(plan, "arousal_norm"):
            a = plan.arousal_norm
            peak = float(a.max())
            m.update(peak_arousal=peak, peak_arousal_time=float(plan.time[a.idxmax()]),
                     arousal_onset=_first_time(plan, a >= AROUSAL_ONSET),
                     last_arousal=float(a.dropna().iloc[-1]),
                     arousal_fell=float(a.dropna().iloc[-1] < FALL_FRACTION * peak) if peak > 0 else math.nan)
        if _has(plan, "valence"):
            v = plan.valence
            vmin, vlast = float(v.min()), float(v.dropna().iloc[-1])
            m.update(min_valence_time=float(plan.time[v.idxmin()]),
                     max_valence_time=float(plan.time[v.idxmax()]), max_valence=float(v.max()),
                     last_valence=vlast,
                     valence_recovery=(vlast - vmin) / abs(vmin) if vmin < 0 else math.nan)
        if _has(plan, "emotion_x"):
            ex = plan.emotion_x
            m.update(min_emotion_x=float(ex.min()), max_emotion_x=float(ex.max()),
                     valence_fall_time=_first_time(plan, ex <= -VALENCE_VISIBLE),
                     neutral_rows=float((ex.dropna().abs() <= VALENCE_VISIBLE).mean()))
        if _has(plan, "replanned"):
            fired = plan.time[plan.replanned.fillna(0).astype(float) > 0]
            m["second_replan_time"] = float(fired.iloc[1]) if len(fired) > 1 else math.nan
        if _has(plan, "g_prag_collision"):
            m["max_abs_g_collision"] = float(plan.g_prag_collision.abs().max())
        if _has(plan, "emotion"):
            m["calm_rows"] = float((plan.emotion.dropna() == "calm").mean())
        m["labels"] = _label_sequence(plan)
        rows.append(m)
    measures = pd.DataFrame(rows)
    if not len(measures):
        return summary.iloc[0:0]
    return summary.merge(measures, on="run_id", how="inner")


# ----------------------------------------------------------------------------------- findings

@dataclass
class Finding:
    scenario: str
    variant: str
    statement: str
    criterion: str
    measured: str
    holds: bool | None  # None: not measurable from these runs

    @property
    def verdict(self) -> str:
        return "n/a" if self.holds is None else ("yes" if self.holds else "**no**")


def _col(df, column):
    return df[column].dropna() if column in df.columns else df.iloc[0:0, 0:0]


def _median(df, column):
    v = _col(df, column)
    return (float(v.median()), len(v)) if len(v) else (math.nan, 0)


def _fraction(df, mask_fn, column=None):
    """Fraction of runs of ``df`` for which ``mask_fn(df)`` holds, over runs with ``column``."""
    if column is not None:
        if column not in df.columns:
            return math.nan, 0
        df = df[df[column].notna()]
    if not len(df):
        return math.nan, 0
    return float(mask_fn(df).astype(bool).mean()), len(df)


def _subsequence(seq, wanted) -> bool:
    it = iter(seq)
    return all(any(label == w for label in it) for w in wanted)


def _near(df, column, target, what) -> tuple[str, bool | None]:
    med, n = _median(df, column)
    if n == 0:
        return f"no {what} in any run", None if column not in df.columns else False
    return f"median {med:.2f} s (n={n} of {len(df)})", abs(med - target) <= TIME_TOLERANCE


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


def _need(df, *columns) -> bool:
    return all(c in df.columns and df[c].notna().any() for c in columns)


def _tol() -> str:
    return f"± {TIME_TOLERANCE:g} s"


def near(desc: str, column: str, target: float, what: str, guard: str | None = None,
         missing: str = "no arousal data"):
    """``(criterion, measure)``: the median of ``column`` over runs within TIME_TOLERANCE of the
    paper's ``target``; n/a (``missing``) when the runs lack the ``guard`` column."""
    def measure(d):
        if guard is not None and not _need(d, guard):
            return missing, None
        return _near(d, column, target, what)
    return f"{desc} {target:g} {_tol()}", measure


def fraction(criterion: str, mask, column: str, threshold: float, what: str):
    """``(criterion, measure)``: at least ``threshold`` of the runs with ``column`` pass ``mask``."""
    def measure(d):
        if not _need(d, column):
            return f"no {column} data", None
        f, n = _fraction(d, mask, column)
        return f"{_pct(f)} of {n} runs {what}", f >= threshold
    return criterion, measure


def collisions(criterion: str, ok):
    """``(criterion, measure)``: the number of collision runs satisfies ``ok(count, runs)``."""
    def measure(d):
        k = int((d.outcome == "collision").sum())
        return f"{k} of {len(d)} runs collided", bool(ok(k, len(d)))
    return criterion, measure


def rise_peak_fall(target: float):
    def measure(d):
        if not _need(d, "peak_arousal"):
            return "no arousal data", None
        rose, n = _fraction(d, lambda x: x.peak_arousal >= AROUSAL_ONSET, "peak_arousal")
        med, _ = _median(d, "peak_arousal_time")
        fell, _ = _fraction(d, lambda x: x.arousal_fell > 0, "arousal_fell")
        text = (f"rises in {_pct(rose)}; median peak at {med:.2f} s; falls after in {_pct(fell)} "
                f"(n={n})")
        return text, bool(rose >= MOST and abs(med - target) <= TIME_TOLERANCE and fell >= MOST)
    return (f"≥ {MOST:.0%} of runs reach arousal_norm ≥ {AROUSAL_ONSET:g}; median peak time "
            f"{target:g} {_tol()}; ≥ {MOST:.0%} end below {FALL_FRACTION:g} × their peak"), measure


def turns_positive(target: float):
    def measure(d):
        if not _need(d, "max_emotion_x"):
            return "no valence data", None
        pos, n = _fraction(d, lambda x: x.max_emotion_x >= VALENCE_VISIBLE, "max_emotion_x")
        med, _ = _median(d, "max_valence_time")
        return (f"positive in {_pct(pos)} of {n} runs; median time of max valence {med:.2f} s",
                bool(pos >= MOST and abs(med - target) <= TIME_TOLERANCE))
    return (f"≥ {MOST:.0%} of runs reach emotion_x ≥ {VALENCE_VISIBLE:g}; median time of max "
            f"valence {target:g} {_tol()}"), measure


def second_replan(target: float):
    def measure(d):
        if not _need(d, "n_replans"):
            return "no replan data", None
        two, n = _fraction(d, lambda x: x.n_replans >= 2, "n_replans")
        med, k = _median(d, "second_replan_time")
        if k == 0:
            return f"a second replan in {_pct(two)} of {n} runs", False
        return (f"a second replan in {_pct(two)} of {n} runs, median at {med:.2f} s",
                bool(two >= MAJORITY and abs(med - target) <= TIME_TOLERANCE))
    return (f"≥ {MAJORITY:.0%} of runs replan twice; median second replan {target:g} {_tol()}",
            measure)


def recovers():
    def measure(d):
        if not _need(d, "arousal_fell", "valence_recovery"):
            return "no emotion data", None
        ok = d[d.outcome != "collision"]
        if not len(ok):
            return f"no run without a collision ({len(d)} of {len(d)} collided)", False
        f, n = _fraction(ok, lambda x: (x.arousal_fell > 0) & (x.valence_recovery >= 0.5),
                         "valence_recovery")
        return f"{_pct(f)} of {n} runs without a collision", bool(f >= MOST)
    return (f"≥ {MOST:.0%} of the runs without a collision end with arousal below "
            f"{FALL_FRACTION:g} × peak and valence at least half-way back from its minimum to 0"), measure


def passes(criterion: str, labels):
    def measure(d):
        if not _need(d, "peak_arousal") or not d.labels.map(len).any():
            return "no label data", None
        f = float(d.labels.map(lambda s: _subsequence(s, labels)).mean())
        return f"{_pct(f)} of {len(d)} runs", f >= MAJORITY
    return criterion, measure


def compliance_compared():
    def measure(d):
        c, n = d[d.variant == "compliant"], d[d.variant == "noncompliant"]
        if not len(c) or not len(n):
            return "needs both variants", None
        if not (_need(c, "min_valence", "max_arousal") and _need(n, "min_valence", "max_arousal")):
            return "no emotion data", None
        cv, nv = c.min_valence.median(), n.min_valence.median()
        ca, na = c.max_arousal.median(), n.max_arousal.median()
        return (f"median min valence {nv:.4g} vs {cv:.4g}; median max arousal {na:.3g} vs {ca:.3g}",
                bool(nv < cv and na > ca))
    return ("medians over runs (summary min_valence, max_arousal): non-compliant < compliant and "
            "non-compliant > compliant"), measure


def negligible():
    from ..model.params import DriverParams

    g_c = abs(DriverParams().g_collision)

    def measure(d):
        if not _need(d, "peak_arousal", "max_abs_g_collision"):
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
        if not _need(d, column):
            return missing, None
        med = _median(d, column)[0]
        text = f"median {_pct(med)} of steps{what}" + (extra(d) if extra else "")
        return text, bool(med >= CALM_ROWS)
    return criterion, measure


def onsets(target: float):
    def measure(d):
        if not _need(d, "peak_arousal", "min_emotion_x"):
            return "no emotion data", None
        a, na = _median(d, "arousal_onset")
        v, nv = _median(d, "valence_fall_time")
        ok = (na > 0 and nv > 0 and abs(a - target) <= TIME_TOLERANCE
              and abs(v - target) <= TIME_TOLERANCE)
        return (f"median arousal onset {_fmt(a) or 'none'} s (n={na}), median valence fall "
                f"{_fmt(v) or 'none'} s (n={nv})", bool(ok))
    return (f"median first time of arousal_norm ≥ {AROUSAL_ONSET:g} and of emotion_x ≤ "
            f"−{VALENCE_VISIBLE:g}: both {target:g} {_tol()}"), measure


def later_and_less():
    def measure(d, others):
        if not _need(d, "valence_recovery") or not _need(others, "valence_recovery"):
            return "needs valence data of runs with and without a collision", None
        rc, ro = d.valence_recovery.median(), others.valence_recovery.median()
        return (f"median recovery {rc:.2f} (collision) vs {ro:.2f} (no collision) of the minimum",
                bool(rc < ro))
    return ("median recovery (last valence − min) / |min| of collision runs < that of the other "
            "runs (a run ends at its collision, so 'later' is not observable)"), measure


@dataclass(frozen=True)
class Check:
    """One row of the findings table: which runs, the paper's statement, and how it is checked
    (the criterion's text and its measure are made together, from one target)."""

    scenario: str
    variant: str  # or "both": the scenario's compliant and non-compliant runs
    runs: str  # "all", "no_collision" or "collision"
    statement: str
    check: tuple  # (criterion, measure(runs) -> (measured, holds)) from a builder above
    against: bool = False  # the measure also gets the variant's runs without a collision


def _checks() -> list[Check]:
    LI, IS, C, N = "lateral_incursion", "intersection", "compliant", "noncompliant"
    brake = f"median first time of ego_accel ≤ {BRAKE_ACCEL:g} m/s²,"
    rows = [
        Check(LI, C, "all", "no collision", collisions("0 collisions", lambda k, n: k == 0)),
        Check(LI, C, "all", "arousal rises as the vehicles approach (peak near 1.4 s), then falls",
              rise_peak_fall(1.4)),
        Check(LI, C, "all", "valence turns positive (peak near 4.2 s)", turns_positive(4.2)),
        Check(LI, C, "all", "no evasive policy", fraction(
            f"≥ {MOST:.0%} of runs stay within {LANE_KEEP:g} m of the start line and "
            f"{SPEED_KEEP:g} m/s of the start speed",
            lambda x: (x.max_abs_lateral < LANE_KEEP) & (x.min_speed >= x.v0 - SPEED_KEEP),
            "max_abs_lateral", MOST, "keep lane and speed")),
        Check(LI, N, "all", "arousal rises from the incursion on (about 0.8 s)", near(
            f"median first time of arousal_norm ≥ {AROUSAL_ONSET:g}:", "arousal_onset", 0.8,
            "arousal onset", guard="peak_arousal")),
        Check(LI, N, "all", "valence falls", fraction(
            f"≥ {MOST:.0%} of runs reach emotion_x ≤ −{VALENCE_VISIBLE:g}",
            lambda x: x.min_emotion_x <= -VALENCE_VISIBLE, "min_emotion_x", MOST, "fall")),
        Check(LI, N, "all", "the ego replans near 3.4 s", near(
            "median first_replan_time", "first_replan_time", 3.4, "replan", guard="n_replans",
            missing="no replan data")),
        Check(LI, N, "all", "it brakes and swerves left", fraction(
            f"≥ {MOST:.0%} of runs slow by ≥ {SPEED_KEEP:g} m/s and move ≥ {SWERVE:g} m left",
            lambda x: (x.min_speed <= x.v0 - SPEED_KEEP) & (x.max_left >= SWERVE), "min_speed",
            MOST, "brake and swerve left")),
        Check(LI, N, "all", "arousal peaks near 3.8 s", near(
            "median time of peak arousal_norm", "peak_arousal_time", 3.8, "arousal",
            guard="peak_arousal")),
        Check(LI, N, "all", "a second replan near 4.6 s", second_replan(4.6)),
        Check(LI, N, "all", "afterwards arousal falls and valence recovers", recovers()),
        Check(LI, N, "all", "circumplex: angry, then relaxed", passes(
            f"≥ {MAJORITY:.0%} of runs visit angry and later relaxed", ("angry", "relaxed"))),
    ]
    rows += [Check(s, "both", "all", "non-compliant runs reach a lower minimum valence and a "
                   "higher maximum arousal than compliant runs", compliance_compared())
             for s in PAPER_SCENARIOS]
    rows += [
        Check(IS, C, "all", "arousal and the collision part of the pragmatic value stay negligible",
              negligible()),
        Check(IS, C, "all", "valence stays neutral", median_share(
            f"median over runs of the fraction of steps with |emotion_x| ≤ {VALENCE_VISIBLE:g} is "
            f"≥ {CALM_ROWS:.0%}", "neutral_rows", "", "no valence data")),
        Check(IS, C, "all", "the ego passes first", fraction(
            f"≥ {MOST:.0%} of runs: no collision and the ego reaches the crossing of the paths first",
            lambda x: (x.ego_first > 0) & (x.outcome != "collision"), "ego_first", MOST,
            "ego first")),
        Check(IS, C, "all", "the label stays calm", median_share(
            f"median over runs of the fraction of steps labelled calm is ≥ {CALM_ROWS:.0%}",
            "calm_rows", " calm", "no label data",
            extra=lambda d: f"; {_pct(float((d.calm_rows >= 1.0).mean()))} of runs calm throughout")),
        Check(IS, N, "all", "after about 3 s arousal rises and valence falls", onsets(3.0)),
        Check(IS, N, "no_collision", "near 5 s the ego brakes", near(
            f"{brake} runs without a collision:", "brake_time", 5.0, "braking")),
        Check(IS, N, "no_collision", "the ego gives up its priority", fraction(
            f"≥ {MAJORITY:.0%} of runs without a collision: the other vehicle reaches the crossing "
            f"of the paths first", lambda x: x.ego_first == 0, "ego_first", MAJORITY, "yield")),
        Check(IS, N, "no_collision", "then arousal drops and valence rises", fraction(
            f"≥ {MOST:.0%} of runs without a collision end with arousal below {FALL_FRACTION:g} × "
            f"peak and valence at least half-way back from its minimum to 0",
            lambda x: (x.arousal_fell > 0) & (x.valence_recovery >= 0.5), "valence_recovery",
            MOST, "recover")),
        Check(IS, N, "all", "some runs end in a collision", collisions(
            "at least one collision, and not every run", lambda k, n: 0 < k < n)),
        Check(IS, N, "collision", "with a collision: braking near 5.2 s", near(
            f"{brake} collision runs:", "brake_time", 5.2, "braking")),
        Check(IS, N, "collision", "with a collision: arousal falls before the impact (the "
              "collision has become certain)", fraction(
                  f"≥ {MAJORITY:.0%} of collision runs: arousal at the last planning step below "
                  f"{FALL_FRACTION:g} × the run's peak", lambda x: x.arousal_fell > 0,
                  "arousal_fell", MAJORITY, "fall")),
        Check(IS, N, "collision", "with a collision: valence recovers later and less",
              later_and_less(), against=True),
        Check(IS, N, "no_collision", "circumplex: angry → sad → relaxed", passes(
            f"≥ {MAJORITY:.0%} of runs without a collision visit angry, sad and relaxed in this "
            f"order", ("angry", "sad", "relaxed"))),
        Check(IS, N, "collision", "with a collision: sad → depressed", passes(
            f"≥ {MAJORITY:.0%} of collision runs visit sad then depressed", ("sad", "depressed"))),
    ]
    return rows


def findings(m) -> list[Finding]:
    """Each finding of ``docs/findings.md`` checked on the run measures ``m`` (see
    :func:`run_measures`): one :class:`Finding` per row of :func:`_checks`, in its order."""
    out = []
    for row in _checks():
        df = m[m.scenario == row.scenario]
        if row.variant != "both":
            df = df[df.variant == row.variant]
        if row.runs == "collision":
            df = df[df.outcome == "collision"]
        elif row.runs == "no_collision":
            df = df[df.outcome != "collision"]
        criterion, measure = row.check
        if not len(df):
            out.append(Finding(row.scenario, row.variant, row.statement, criterion, "no runs", None))
            continue
        if row.against:
            others = m[(m.scenario == row.scenario) & (m.variant == row.variant)
                       & (m.outcome != "collision")]
            measured, holds = measure(df, others)
        else:
            measured, holds = measure(df)
        out.append(Finding(row.scenario, row.variant, row.statement, criterion, measured, holds))
    return out


# ------------------------------------------------------------------------------------- tables

def _cell(value) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def _sequence_text(seq, limit: int = 8) -> str:
    return " → ".join(seq[:limit]) + (f" → … ({len(seq)} in all)" if len(seq) > limit else "")


def _table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _fmt(x, digits=2) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _quantile_row(values):
    v = values.dropna()
    if not len(v):
        return ["0"] + [""] * 6
    q = v.quantile([0.1, 0.25, 0.5, 0.75, 0.9])
    return [str(len(v)), _fmt(v.mean())] + [_fmt(q[p]) for p in (0.1, 0.25, 0.5, 0.75, 0.9)]


def outcome_table(summary) -> list[list[str]]:
    rows = []
    for (scenario, variant), g in summary.groupby(["scenario", "variant"], sort=False):
        counts = g.outcome.value_counts()
        rows.append([scenario, variant, str(len(g))] + [str(int(counts.get(k, 0)))
                                                        for k in OUTCOMES + ("error",)])
    return rows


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


def load_finished(out, batch=None):
    """The batch in ``out`` as a report reads it: ``(traces, summary, state, finished)``, with
    ``finished`` the summary rows of the runs that did not fail and ``traces`` theirs alone.
    ``batch``: :func:`~.plot.load_batch` of ``out``, if the caller has read it already."""
    from .batch import load_state
    from .plot import load_batch

    traces, summary = load_batch(out) if batch is None else batch
    finished = summary[summary.outcome != "error"]
    return traces[traces.run_id.isin(finished.run_id)], summary, load_state(out), finished


def measure_batch(out, batch=None):
    """What :func:`write_report` computes from the batch in ``out`` before it writes a line:
    ``(summary, state, finished, measures)``, the last :func:`run_measures` of the finished runs.
    ``batch``: :func:`~.plot.load_batch` of ``out``, if the caller has read it already."""
    traces, summary, state, finished = load_finished(out, batch)
    return summary, state, finished, run_measures(traces, finished)


def write_report(out, wall_seconds: float | None = None, command: str | None = None,
                 resumed: int = 0, measured=None) -> Path:
    """Write ``out/report.md`` from the batch in ``out``; returns its path.

    ``measured``: :func:`measure_batch` of ``out``, if the caller has it already."""
    out = Path(out)
    summary, state, finished, m = measure_batch(out) if measured is None else measured
    per_variant = summary.groupby(["scenario", "variant"]).size()
    lines = ["# Reproduction report", ""]
    lines.append("Generated by `aif-sumo` from the run outputs in this directory "
                 "(`summary.csv`, `traces.csv`); every number below is measured from them.")
    lines.append("")
    if command:
        lines.append(f"- command: `{command}`")
    lines.append(f"- controller: `{state.get('controller', '?')}`; overrides: "
                 f"{', '.join(f'`{k}={v}`' for k, v in state.get('overrides', [])) or 'none'}")
    lines.append(f"- runs: {len(summary)} ({', '.join(f'{s}/{v}: {n}' for (s, v), n in per_variant.items())}), "
                 f"{int((summary.outcome == 'error').sum())} failed")
    lines.append(f"- machine: {machine()}")
    if wall_seconds is not None:
        text = f"- wall time: {wall_seconds:.0f} s ({wall_seconds / 60:.1f} min), runs, figures and report"
        if resumed:
            text += f"; {resumed} runs were already finished and not redone in this invocation"
        lines.append(text)
    if "wall_seconds" in summary and summary.wall_seconds.notna().any():
        lines.append(f"- run time (wall_seconds) summed over runs: {summary.wall_seconds.sum():.0f} s "
                     f"(median {summary.wall_seconds.median():.1f} s per run)")
    lines += ["", "## Outcomes", "",
              _table(["scenario", "variant", "runs"] + list(OUTCOMES) + ["error"], outcome_table(summary)),
              "", "`avoided`: a conflict (constant-velocity extrapolation overlapping within 3 s) "
              "without a collision; `no_conflict`: neither.", ""]

    qh = ["scenario", "variant", "n", "mean", "q10", "q25", "median", "q75", "q90"]
    lines += ["## First replan time (s)", ""]
    rows = []
    for (s, v), g in finished.groupby(["scenario", "variant"], sort=False):
        rows.append([s, v] + _quantile_row(g.first_replan_time))
    lines += [_table(qh, rows), "",
              "n: runs that replanned at least once. Replans per run: " +
              "; ".join(f"{s}/{v} median {_fmt(g.n_replans.median(), 0) or 'n/a'}"
                        for (s, v), g in finished.groupby(["scenario", "variant"], sort=False)), ""]

    lines += ["## Times of peak arousal and minimum valence (s)", ""]
    rows = []
    if len(m):
        for (s, v, o), g in m.groupby(["scenario", "variant", "outcome"], sort=False):
            for column, what in (("peak_arousal_time", "peak arousal"), ("min_valence_time", "min valence")):
                if column in g:
                    rows.append([s, f"{v} · {o}", what] + _quantile_row(g[column]))
    if rows:
        lines += [_table(["scenario", "runs", "time of"] + qh[2:], rows), ""]
    else:
        lines += ["No arousal or valence in the traces (the controller does not compute them).", ""]

    lines += ["## Circumplex labels visited", ""]
    rows = []
    if len(m) and m.labels.map(len).any():
        for (s, v, o), g in m.groupby(["scenario", "variant", "outcome"], sort=False):
            visits = [_pct(float(g.labels.map(lambda seq, lab=lab: lab in seq).mean())) for lab in LABELS]
            common, count = Counter(_sequence_text(seq) for seq in g.labels).most_common(1)[0]
            rows.append([s, f"{v} · {o}", str(len(g))] + visits + [f"{common} ({count}/{len(g)})"])
        lines += ["Fraction of runs that visit each label at least once, and the most common "
                  "sequence of labels (consecutive repeats merged).", "",
                  _table(["scenario", "runs", "n"] + list(LABELS) + ["most common sequence"], rows), ""]
    else:
        lines += ["No emotion labels in the traces (the controller does not compute them).", ""]

    lines += ["## The paper's findings", ""]
    found = findings(m) if len(m) else []
    found = [f for f in found if f.scenario in set(finished.scenario)]
    if found:
        held = sum(f.holds is True for f in found)
        failed = sum(f.holds is False for f in found)
        lines += [f"{held} of {len(found)} hold, {failed} do not, {len(found) - held - failed} "
                  f"cannot be checked from these runs (n/a).", "",
                  _table(["scenario", "variant", "paper", "criterion", "measured", "holds"],
                         [[f.scenario, f.variant, f.statement, f.criterion, f.measured, f.verdict]
                          for f in found]), ""]
    else:
        lines += ["None of the paper's scenarios (lateral_incursion, intersection) is in this batch.", ""]

    figures = sorted((out / "figures").glob("*.png"))
    if figures:
        lines += ["## Figures", ""]
        for fig in figures:
            lines += [f"![{fig.stem}](figures/{fig.name})", ""]
    path = out / "report.md"
    write_atomic(path, ("\n".join(lines).rstrip() + "\n").encode("utf-8"))
    return path


# ---------------------------------------------------------------------------------- reproduce

def paper_scenarios() -> list[Path]:
    """The four sumocfgs of the paper's experiment, from the ``scenarios/`` beside the package."""
    import aif_controller

    root = Path(aif_controller.__file__).resolve().parents[1] / "scenarios"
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
    from .batch import is_finished, plan_runs, run_batch
    from .plot import load_batch, start_plots

    t0 = time.perf_counter()
    if runs < 2 or runs % 2:
        raise UserError(f"--runs {runs}: needs an even number ≥ 2 (half compliant, half non-compliant)")
    cfgs = paper_scenarios()
    from .batch import load_state

    other = load_state(Path(out)).get("paper")
    if other not in (None, "emotion"):
        raise UserError(f"{out}: holds the runs of reproduce --paper {other}; resuming would mix "
                        f"them. Use another --out directory")
    overrides = list(overrides)
    if save_predictions:
        overrides.append(("save_predictions", "true", "reproduce"))
    out = Path(out)
    resumed = sum(is_finished(s) for s in plan_runs(cfgs, runs // 2, out, controller, None, overrides))
    jobs = jobs or os.cpu_count() or 1
    run_batch(cfgs, runs // 2, jobs, out, controller=controller,
              overrides=overrides, executor=executor, scheduler=scheduler, progress=progress)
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


PAPERS = ("emotion", "collision-avoidance")


def add_reproduce_parser(sub) -> None:
    from ..options import add_controller_option, add_set_option
    from .batch import add_executor_options

    p = sub.add_parser("reproduce", help="run a paper's experiment: batch, figures and report",
                       description="Run the experiment of a paper, then draw the figures and write "
                                   "DIR/report.md. --paper emotion (the default): both scenarios of "
                                   "the emotion paper, half the runs compliant and half "
                                   "non-compliant. --paper collision-avoidance: the three scenarios "
                                   "of the collision-avoidance paper with its runs per condition "
                                   "(docs/reproduction-collision-avoidance.md). Resumable like "
                                   "`aif-sumo batch`.")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--paper", choices=PAPERS, default="emotion",
                   help="whose experiment: emotion (default) or collision-avoidance")
    p.add_argument("--runs", type=int, default=None, metavar="N",
                   help="emotion: runs per scenario, an even number (default 128: 64 + 64); "
                        "collision-avoidance: runs per condition (default: the paper's, 32 per "
                        "lead-braking condition, 64 per incursion and 96 per right-turn variant)")
    p.add_argument("--only", action="append", default=[], metavar="GLOB",
                   help="collision-avoidance: only the conditions whose scenario/variant matches "
                        "(repeatable), e.g. 'lead_vehicle_braking/v10_*'")
    add_controller_option(p)
    add_set_option(p, every_run=True)
    p.add_argument("--no-predictions", action="store_true",
                   help="emotion: do not save predictions.npz (about 1.4 MB per run); the trajectory "
                        "figures then show no predicted paths (collision-avoidance runs save none)")
    add_executor_options(p)
    p.set_defaults(func=_cmd_reproduce)


def _cmd_reproduce(args) -> int:
    from ..options import overrides_from_args

    command = "aif-sumo " + " ".join(sys.argv[1:]) if sys.argv[1:] else None
    if args.paper == "collision-avoidance":
        from .collision_avoidance import reproduce_ca

        path, wall = reproduce_ca(args.out, runs=args.runs, only=args.only, jobs=args.jobs,
                                  controller=args.controller, overrides=overrides_from_args(args),
                                  executor=args.executor, scheduler=args.scheduler,
                                  progress=not args.no_progress, command=command)
    else:
        if args.only:
            raise UserError("--only selects conditions of --paper collision-avoidance; the emotion "
                            "paper's experiment always runs both of its scenarios")
        path, wall = reproduce(args.out, runs=128 if args.runs is None else args.runs,
                               jobs=args.jobs, controller=args.controller,
                               overrides=overrides_from_args(args), executor=args.executor,
                               scheduler=args.scheduler, save_predictions=not args.no_predictions,
                               progress=not args.no_progress, command=command)
    print(f"report:  {path}")
    print(f"figures: {Path(args.out) / 'figures'}")
    print(f"wall time: {wall:.1f} s ({wall / 60:.1f} min)")
    return 0
