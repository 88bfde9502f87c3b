"""``aif-sumo reproduce --paper collision-avoidance``: the experiment of the collision-avoidance
paper the emotion paper builds on, and its report (``docs/reproduction-collision-avoidance.md``).

The experiment (:data:`EXPERIMENT`) is the three scenarios of ``docs/scenarios.md`` with the
paper's number of runs per condition: 32 per lead-vehicle braking condition (28 conditions), 64 per
lateral-incursion variant (shallow, medium, steep) and 96 per right-turn conflict variant
(stopped, rolling), 1280 runs. ``--runs N`` runs N per condition instead and ``--only GLOB``
keeps the conditions whose ``scenario/variant`` matches (quick checks). The runs go through the
batch machinery (:func:`~..batch.execute_specs`: one directory per run, ``complete.json``, resume,
``--jobs``, ``--executor dask``); the batch directory remembers the paper, so a directory of the
emotion paper's reproduction is never resumed as this one.

Responses, per run, as the paper extracts them (constants below):

- the **stimulus onset** is the last planning step before the other vehicle's speed or heading
  first changes (the lead starts braking, the incursion starts, the right-turner is released):
  its manoeuvre starts within the following planning step, so the onset is known to one step;
- a **brake response** is the first planning step after the onset with ``ego_accel <
  BRAKE_ACCEL`` (strictly below: :func:`~..findings.brakes`); a **steer response** the first after it with ``|ego_delta| >=
  STEER_RESPONSE`` (5° at the steering wheel), its direction the sign of ``ego_delta`` then (+:
  left, towards the opposite lane); what the driver did before the stimulus is no response to it;
- a response *time* is the response's time minus the stimulus onset (at least one planning
  step); the **response** is the earlier of the two.

Each lead-braking run also gets its :func:`strategy` (collision, left the road, lane change,
brake + steer, brake only, or neither of the last three), and each right-turn conflict run its
set-up (:func:`release_measures`), to set them beside the published model's own runs
(:mod:`.ca_deposit`, :func:`deposit_comparison`).

:func:`write_ca_report` writes ``report.md``: the outcomes, the response times per condition, each
finding the paper states as a row of :func:`ca_checks` (the paper's statement and number, the
criterion, the measured value, whether it holds), the comparison with the published model's own
runs, the emotions each scenario produces and their labels' stability, figures.
"""
from __future__ import annotations

import fnmatch
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...cosim.controllers import check_controller
from ...cosim.outputs import FAILED, make_directory
from ...errors import UserError
from ..batch import EXECUTORS, check_overrides, check_state, execute_specs, is_finished, plan_runs
from ..findings import (BRAKE_ACCEL, LABEL_COLUMNS, MAJORITY, STABILITY_COLUMNS, STABLE_CHANGES,
                        Check, Finding, brakes, evaluate, figure_section, findings_section, first,
                        fmt, has, header, label_cells, label_changes, label_sequence,
                        load_finished, median, outcome_table, pct, per_run, plan_rows,
                        scenarios_root, stability_cells, table, verdict, write_markdown)
from ..plot import FIGURES_DIR, _figure, _save, load_batch, plot_scenario
from . import ca_deposit

PAPER = "collision-avoidance"
LVB, LI, RT = "lead_vehicle_braking", "lateral_incursion", "right_turn_conflict"
#: (scenario directory, variant stems or a glob, runs per condition in the paper)
EXPERIMENT = ((LVB, "v*_thw*", 32), (LI, ("shallow", "medium", "noncompliant"), 64),
              (RT, ("stopped", "rolling"), 96))
#: what the report calls a variant (the steep incursion is the shipped non-compliant one)
VARIANT_LABELS = {(LI, "noncompliant"): "steep"}
INCURSION_ORDER = ("shallow", "medium", "steep")

STEER_RESPONSE = 0.0077  # rad: a steer response is a steering angle of at least this
#: the lead-braking net's lane width (m) and the cars' footprint (m), docs/scenarios.md
LANE_WIDTH, CAR_LENGTH, CAR_WIDTH = 3.65, 4.2, 1.72
#: the strategies of a lead-braking run (:func:`strategy`): the deposit's, then ours beyond them
OTHER_STRATEGIES = ("steer only", "neither")
STRATEGIES = ca_deposit.SHARES + OTHER_STRATEGIES
RT_TOLERANCE = 0.3  # s: "about 1 s" is a median within this of 1 s
RATE_TOLERANCE = 0.15  # a collision rate "as the paper's" is within 15 percentage points of it
SAME_ONSET = 0.5  # s: medians "about the same" lie within this of each other
#: against the deposit (ca_deposit): a median brake response within DEPOSIT_RT_TOLERANCE (s) of
#: the deposit's, a share within RATE_TOLERANCE of its value or range; our road departures at
#: most ROAD_DEPARTURE_LIMIT whatever the deposit's (its 25 m/s departures are that model's fault)
DEPOSIT_RT_TOLERANCE = 0.4
ROAD_DEPARTURE_LIMIT = 0.05
#: the right-turn conflict's set-up against the deposit's: (column, what, unit, tolerance beyond
#: the deposit's value or range)
RELEASE_COLUMNS = (("start_speed", "ego's speed at the start", "m/s", 0.5),
                   ("start_distance", "ego's distance at the start", "m", 2.0),
                   ("release_tta", "ego's time to arrival at the release", "s", 0.3),
                   ("release_other_speed", "other car's speed at the release", "m/s", 1.0))
_CONDITION = re.compile(r"v(?P<v>\d+(?:\.\d+)?)_thw(?P<g>\d+(?:\.\d+)?)$")


# -------------------------------------------------------------------------------- experiment

def experiment_configs(only=()) -> list[tuple[Path, int]]:
    """``(sumocfg, paper's runs)`` of every condition, in the order of :data:`EXPERIMENT`, kept by
    the ``only`` globs on ``scenario/variant`` if any; a UserError if a file is missing or a glob
    keeps nothing."""
    root = scenarios_root()
    found = []
    for scenario, variants, runs in EXPERIMENT:
        if isinstance(variants, str):
            cfgs = sorted((root / scenario).glob(f"{variants}.sumocfg"), key=_condition_order)
        else:
            cfgs = [root / scenario / f"{v}.sumocfg" for v in variants]
        missing = [str(c) for c in cfgs if not c.is_file()]
        if missing or not cfgs:
            raise UserError(f"reproduce --paper {PAPER}: scenarios missing under {root / scenario} "
                            f"({', '.join(missing) or variants}); run from a checkout of the "
                            f"repository, whose scenarios/ directory sits beside the package")
        found += [(c, runs) for c in cfgs]
    for pattern in only:
        if not any(fnmatch.fnmatch(f"{c.parent.name}/{c.stem}", pattern) for c, _ in found):
            raise UserError(f"--only {pattern}: matches none of the experiment's conditions "
                            f"(scenario/variant, e.g. '{LVB}/v10_*' or '{LI}/medium')")
    if only:
        found = [(c, n) for c, n in found
                 if any(fnmatch.fnmatch(f"{c.parent.name}/{c.stem}", p) for p in only)]
    return found


def _condition_order(cfg: Path):
    m = _CONDITION.match(cfg.stem)
    return (float(m["v"]), float(m["g"])) if m else (math.inf, cfg.stem)


def plan_experiment(out, runs: int | None, only, controller: str, overrides):
    """The :class:`~..batch.RunSpec` of every run: ``runs`` per condition, else the paper's."""
    if runs is not None and runs < 1:
        raise UserError(f"--runs {runs}: need at least 1 run per condition")
    specs = []
    for cfg, paper_runs in experiment_configs(only):
        specs += plan_runs([cfg], runs or paper_runs, Path(out), controller, None, overrides)
    return specs


def reproduce_ca(out, runs: int | None = None, only=(), jobs: int = 1,
                 controller: str = "active_inference", overrides=(), executor: str = "local",
                 scheduler: str | None = None, progress: bool = True, command: str | None = None):
    """Run the experiment (resumable), draw the figures, write ``report.md``.

    Returns ``(report_path, wall_seconds)``.
    """
    t0 = time.perf_counter()
    if executor not in EXECUTORS:
        raise UserError(f"--executor {executor}: choose one of {', '.join(EXECUTORS)}")
    check_controller(controller)
    if jobs < 1:
        raise UserError(f"--jobs {jobs}: need at least one")
    out = Path(out)
    overrides = tuple(tuple(o) for o in overrides)
    specs = plan_experiment(out, runs, only, controller, overrides)
    check_overrides(list(dict.fromkeys(s.sumocfg for s in specs)), None, overrides)
    make_directory(out)
    check_state(out, specs, controller, None, overrides, extra={"paper": PAPER})
    resumed = sum(is_finished(s) for s in specs)
    execute_specs(specs, out, jobs, executor=executor, scheduler=scheduler, progress=progress)
    plot_ca(out)
    path = write_ca_report(out, wall_seconds=time.perf_counter() - t0, command=command,
                           resumed=resumed)
    return path, time.perf_counter() - t0


# ------------------------------------------------------------------------------------ measures

def stimulus_onset(tr) -> float:
    """Time of the last planning step before the other vehicle's speed or heading first changes
    (NaN if they never change); ``tr``: one run's trace rows in time order."""
    sub = tr[tr.other_speed.notna()]
    if len(sub) < 2:
        return math.nan
    v, h = sub.other_speed.to_numpy(float), sub.other_heading.to_numpy(float)
    changed = (np.abs(v - v[0]) > 1e-6) | (np.abs(np.angle(np.exp(1j * (h - h[0])))) > 1e-6)
    idx = np.flatnonzero(changed)
    return float(sub.time.iloc[idx[0] - 1]) if idx.size and idx[0] > 0 else math.nan


def response_measures(tr) -> dict:
    """The responses of one run (module docstring); ``tr`` in time order."""
    plan = plan_rows(tr)
    onset = stimulus_onset(tr)
    after = plan.time.to_numpy(float) > onset + 1e-9  # a response follows the stimulus
    accel = plan.ego_accel.to_numpy(float)
    brake_t, brake_i = first(plan, after & brakes(accel, inclusive=False))
    m = {"onset": onset, "brake_time": brake_t, "brake_rt": brake_t - onset,
         "max_decel": float(max(0.0, -np.nanmin(accel[after]))) if after.any() else math.nan}
    if "ego_delta" in plan and plan.ego_delta.notna().any():
        delta = plan.ego_delta.to_numpy(float)
        steer_t, steer_i = first(plan, after & (np.abs(delta) >= STEER_RESPONSE))
        m.update(steer_known=True, steer_time=steer_t, steer_rt=steer_t - onset,
                 steer_dir=("left" if delta[steer_i] > 0 else "right") if steer_i is not None else "")
    else:  # the controller reports no steering angle (SUMO's driver): not measurable
        m.update(steer_known=False, steer_time=math.nan, steer_rt=math.nan, steer_dir="")
    times = [t for t in (m["brake_time"], m["steer_time"]) if not math.isnan(t)]
    m["response_rt"] = min(times) - onset if times else math.nan
    if brake_i is not None and "other_gap" in plan:
        row = plan.iloc[brake_i]
        closing = float(row.ego_speed) - float(row.other_speed)
        gap = float(row.other_gap) if row.other_gap == row.other_gap else math.nan
        m["inv_ttc_at_brake"] = closing / gap if gap > 0 and closing > 0 else math.nan
    else:
        m["inv_ttc_at_brake"] = math.nan
    if "arousal_norm" in plan and plan.arousal_norm.notna().any():
        m["peak_arousal"] = float(plan.arousal_norm.max())
    m["labels"] = label_sequence(plan)
    if has(plan, "emotion"):
        m["label_changes"], m["label_changes_per_min"] = label_changes(plan.emotion, plan.time)
    return m


def run_measures(tr) -> dict:
    """:func:`response_measures` of one run, the :func:`strategy` of a lead-braking run and the
    :func:`release_measures` of a right-turn conflict."""
    m = response_measures(tr)
    if len(tr) and tr.scenario.iloc[0] == LVB:
        m["strategy"] = strategy(tr, m)
    elif len(tr) and tr.scenario.iloc[0] == RT:
        m.update(release_measures(tr, m["onset"]))
    return m


def _distance_ahead(row) -> float:
    """Metres from the ego's front bumper to the other vehicle's centre, along the ego's heading
    (the right-turner's centre line as it crosses the ego's path)."""
    h = float(row.ego_heading)
    return ((float(row.other_x) - float(row.ego_x)) * math.cos(h)
            + (float(row.other_y) - float(row.ego_y)) * math.sin(h) - 0.5 * CAR_LENGTH)


def release_measures(tr, onset: float) -> dict:
    """The set-up of one right-turn conflict run, as the deposit gives it: the ego's speed (m/s)
    and :func:`_distance_ahead` (m) at its first row, and at the other car's release (the
    stimulus ``onset``, s) the ego's time to arrival there (distance over speed, s) and the other
    car's speed (m/s); NaN where the trace has no other vehicle then."""
    first_row = tr.iloc[0]
    out = {"start_speed": float(first_row.ego_speed),
           "start_distance": _distance_ahead(first_row) if first_row.other_x == first_row.other_x
           else math.nan, "release_tta": math.nan, "release_other_speed": math.nan}
    at = tr[np.isclose(tr.time.to_numpy(float), onset)] if not math.isnan(onset) else tr.iloc[0:0]
    if len(at) and at.other_x.iloc[0] == at.other_x.iloc[0]:
        row = at.iloc[0]
        out["release_tta"] = (_distance_ahead(row) / float(row.ego_speed)
                              if float(row.ego_speed) > 0 else math.nan)
        out["release_other_speed"] = float(row.other_speed)
    return out


def _road_frame(tr):
    """Along (m, forward) and lateral (m, + left) offsets of the ego's centre, the other
    vehicle's along offset, and the ego's heading relative to the road (rad), all in the frame of
    the ego's first row: its lane's centre line (the ego starts on it, ``docs/scenarios.md``)."""
    x0, y0, h0 = (float(tr[c].iloc[0]) for c in ("ego_x", "ego_y", "ego_heading"))
    c, s = math.cos(h0), math.sin(h0)
    ex, ey = tr.ego_x.to_numpy(float) - x0, tr.ego_y.to_numpy(float) - y0
    ox, oy = tr.other_x.to_numpy(float) - x0, tr.other_y.to_numpy(float) - y0
    return ex * c + ey * s, -ex * s + ey * c, ox * c + oy * s, tr.ego_heading.to_numpy(float) - h0


def strategy(tr, m: dict | None = None) -> str:
    """What the ego of one lead-braking run did (:data:`STRATEGIES`, ``docs/reproduction-
    collision-avoidance.md``, Strategies); ``tr``: its trace rows in time order, ``m`` its
    :func:`response_measures` (computed if None).

    In the lane frame of :func:`_road_frame` the ego's lane spans lateral offsets
    ``[-LANE_WIDTH/2, LANE_WIDTH/2]`` and the adjacent lane, on its left, up to
    ``3 LANE_WIDTH/2``: the road's edges. The first that applies, in this order:

    - ``collision``: the trace has its collision row;
    - ``left the road``: at some row a corner of the footprint (``CAR_LENGTH`` × ``CAR_WIDTH``
      at ``ego_heading``) lies beyond an edge;
    - ``lane change``: the centre crosses into the adjacent lane (lateral > LANE_WIDTH/2) and,
      at that row or later, is ahead of the lead's centre along the lane;
    - ``brake + steer``: a brake response and, at some row, a corner of the footprint beyond
      its lane's edge (it left its lane, in part or, not passing the lead, whole);
    - ``brake only``: a brake response, the footprint always within its lane (steering inside
      the lane is lane keeping, as the published model's "braking without leaving the lane");
    - ``steer only``: the footprint beyond its lane's edge without braking;
    - ``neither``.
    """
    m = response_measures(tr) if m is None else m
    if "collision" in tr and (tr.collision.fillna(0).astype(float) > 0).any():
        return "collision"
    along, lateral, other_along, dh = _road_frame(tr)
    half_across = 0.5 * CAR_LENGTH * np.abs(np.sin(dh)) + 0.5 * CAR_WIDTH * np.abs(np.cos(dh))
    beyond = (lateral - half_across < -0.5 * LANE_WIDTH) | (lateral + half_across > 1.5 * LANE_WIDTH)
    if beyond.any():
        return "left the road"
    crossed = np.flatnonzero(lateral > 0.5 * LANE_WIDTH)
    ahead = along > other_along  # False where the trace has no other vehicle (NaN)
    if crossed.size and ahead[crossed[0]:].any():
        return "lane change"
    braked = not math.isnan(m["brake_time"])
    steered = bool(((lateral + half_across > 0.5 * LANE_WIDTH)
                    | (lateral - half_across < -0.5 * LANE_WIDTH)).any())
    if braked:
        return "brake + steer" if steered else "brake only"
    return "steer only" if steered else "neither"


def labelled(runs):
    """``runs`` (a frame with ``scenario`` and ``variant``) with each variant as the report
    calls it (``VARIANT_LABELS``)."""
    return runs.assign(variant=[VARIANT_LABELS.get((s, v), v)
                                for s, v in zip(runs.scenario, runs.variant)])


def ca_measures(traces, summary):
    """One row per finished run: the summary's columns, the condition (``speed``, ``thw`` of a
    lead-braking run), the report's ``label`` of its variant and :func:`run_measures`."""
    m = per_run(traces, summary, run_measures)
    if not len(traces):
        return m
    cond = m.variant.astype(str).str.extract(_CONDITION)
    m["speed"], m["thw"] = cond["v"].astype(float), cond["g"].astype(float)
    m["label"] = labelled(m).variant
    m["collided"] = m.outcome == "collision"
    return m


# ------------------------------------------------------------------------------------ findings

def _secs(x: float) -> str:
    return "none" if math.isnan(x) else f"{x:.2f} s"


def _by(d, label):
    return d[d.label == label]


def _rt_near_one(d):
    near = d[(d.thw >= 0.5 - 1e-9) & (d.thw <= 1.5 + 1e-9)]
    med, n = median(near.brake_rt), int(near.brake_rt.notna().sum())
    if not len(near):
        return "no runs at gaps 0.5–1.5 s", None
    if n == 0:
        return f"no brake response in {len(near)} runs", False
    return f"median {med:.2f} s (n={n} of {len(near)})", abs(med - 1.0) <= RT_TOLERANCE


def _collisions_only_at_half(d):
    at = d[np.isclose(d.thw, 0.5)]
    above = d[d.thw > 0.5 + 1e-9]
    per = ", ".join(f"{g:g} s: {int(x.collided.sum())}/{len(x)}" for g, x in d.groupby("thw"))
    if not len(at) or not len(above):
        return f"needs the 0.5 s gap and larger ones ({per})", None
    return per, bool(at.collided.any() and not above.collided.any())


def _decel_with_urgency(d):
    ok = d[d.inv_ttc_at_brake.notna() & d.max_decel.notna()]
    if len(ok) < 3 or ok.inv_ttc_at_brake.nunique() < 2:
        return f"{len(ok)} runs with a brake response", None
    rho = float(ok.inv_ttc_at_brake.rank().corr(ok.max_decel.rank()))
    return f"Spearman ρ = {rho:.2f} (n={len(ok)})", rho > 0


def _swerve(label, direction):
    def measure(d):
        g = _by(d, label)
        dirs = g.steer_dir[g.steer_dir != ""]
        if not len(g):
            return "no runs", None
        if not g.steer_known.any():
            return "no steering angle in the traces", None
        if not len(dirs):
            return f"no steer response in {len(g)} runs", False
        share = float((dirs == direction).mean())
        return (f"{(dirs == 'left').sum()} left, {(dirs == 'right').sum()} right of {len(dirs)} "
                f"steering runs ({len(g)} runs)", share > MAJORITY)
    return measure


def _rate(label, paper_rate):
    def measure(d):
        g = _by(d, label)
        if not len(g):
            return "no runs", None
        rate = float(g.collided.mean())
        return (f"{pct(rate)} ({int(g.collided.sum())} of {len(g)})",
                abs(rate - paper_rate) <= RATE_TOLERANCE)
    return measure


def _medians(d, column, labels):
    return {lab: (median(_by(d, lab)[column]), int(_by(d, lab)[column].notna().sum())) for lab in labels}


def _brake_same(d):
    meds = _medians(d, "brake_rt", INCURSION_ORDER)
    text = "; ".join(f"{lab} {_secs(m)} (n={n})" for lab, (m, n) in meds.items())
    vals = [m for m, n in meds.values() if n]
    if len(vals) < len(INCURSION_ORDER):
        return text, False
    return text, (max(vals) - min(vals)) <= SAME_ONSET


def _steer_earlier(d):
    meds = _medians(d, "steer_rt", INCURSION_ORDER)
    text = "; ".join(f"{lab} {_secs(m)} (n={n})" for lab, (m, n) in meds.items())
    vals = [m for m, _ in meds.values()]
    if not d.steer_known.any():
        return "no steering angle in the traces", None
    if any(math.isnan(v) for v in vals):
        return text, False
    return text, bool(vals[0] < vals[1] < vals[2])


def _window(column, lo, hi):
    def measure(d):
        med, n = median(d[column]), int(d[column].notna().sum())
        if n == 0:
            return f"no brake response in {len(d)} runs", False
        return f"median {med:.2f} s (n={n} of {len(d)})", lo <= med <= hi
    return measure


def _rt_stopped_later(d):
    s, r = median(_by(d, "stopped").response_rt), median(_by(d, "rolling").response_rt)
    text = f"median response time stopped {_secs(s)}, rolling {_secs(r)}"
    if math.isnan(s) or math.isnan(r):
        return text, False
    return text, s > r


def _rolling_collides_more(d):
    s, r = _by(d, "stopped"), _by(d, "rolling")
    if not len(s) or not len(r):
        return "needs both variants", None
    return (f"rolling {pct(float(r.collided.mean()))} ({int(r.collided.sum())}/{len(r)}), stopped "
            f"{pct(float(s.collided.mean()))} ({int(s.collided.sum())}/{len(s)})",
            bool(r.collided.mean() > s.collided.mean()))


def _silent_collisions(d):
    r = _by(d, "rolling")
    if not len(r):
        return "no runs", None
    silent = r.collided & r.response_rt.isna()
    rate = float(silent.mean())
    return f"{pct(rate)} ({int(silent.sum())} of {len(r)})", abs(rate - 0.10) <= RATE_TOLERANCE


def _check(scenario: str, variant: str, statement: str, paper: str, criterion: str,
           measure) -> Check:
    """A row of :func:`ca_checks`, measured on all the scenario's runs (the measure picks its
    variants by their report label)."""
    return Check(scenario, variant, statement, criterion, measure, paper=paper)


def ca_checks() -> list[Check]:
    """Every finding of the paper the report checks, in one table."""
    pct = f"± {RATE_TOLERANCE * 100:.0f} percentage points"
    return [
        _check(LVB, "gaps 0.5–1.5 s", "response time is about 1 s over time gaps 0.5–1.5 s", "≈ 1 s",
                f"median brake response time (ego_accel < {BRAKE_ACCEL:g} m/s², from the lead's "
                f"brake onset) over the runs at gaps 0.5–1.5 s within ± {RT_TOLERANCE:g} s of 1 s",
                _rt_near_one),
        _check(LVB, "all", "collisions happen only at the 0.5 s time gap", "only at 0.5 s",
                "at least one collision at 0.5 s and none at a larger gap", _collisions_only_at_half),
        _check(LVB, "all", "deceleration magnitude rises with inverse TTC at brake onset", "rises",
                "rank correlation of the run's largest deceleration with its closing speed / gap "
                "at the brake response > 0", _decel_with_urgency),
        _check(LI, "steep", "steep incursions draw swerves to the left (towards the opposite lane)", "left",
                f"more than {MAJORITY:.0%} of the steep runs' steer responses (|ego_delta| ≥ "
                f"{STEER_RESPONSE:g} rad) are to the left", _swerve("steep", "left")),
        _check(LI, "shallow", "shallow incursions draw swerves to the right (towards the shoulder)", "right",
                f"more than {MAJORITY:.0%} of the shallow runs' steer responses are to the right",
                _swerve("shallow", "right")),
        _check(LI, "medium", "collision rate", "82.3 %", f"within {pct} of the paper's",
                _rate("medium", 0.823)),
        _check(LI, "shallow", "collision rate", "6.3 %", f"within {pct} of the paper's",
                _rate("shallow", 0.063)),
        _check(LI, "all", "brake onset is about the same across the incursion variants", "about the same",
                f"the variants' median brake response times (from the incursion onset) lie within "
                f"{SAME_ONSET:g} s of each other", _brake_same),
        _check(LI, "all", "steering comes earlier from steep to shallow", "shallow < medium < steep",
                "median steer response times (from the incursion onset): shallow < medium < steep",
                _steer_earlier),
        _check(LI, "all", "brake responses at about 3.5–4.5 s (humans; the model close to them)",
                "3.5–4.5 s", "median time of the brake response from the start of the run (the "
                "incursion starts at 0.4 s) in [3.5, 4.5] s", _window("brake_time", 3.5, 4.5)),
        _check(RT, "both", "intersection reaction times: later when the other vehicle starts from its "
                "stop line than when it rolls over it (model medians within 0.2 s of the humans')",
                "stopped > rolling", "median response time (the earlier of brake and steer, from "
                "the other vehicle's release at its stop line): stopped > rolling",
                _rt_stopped_later),
        _check(RT, "rolling", "in the rolling variant many drivers collided", "many (humans)",
                "the rolling variant's collision rate exceeds the stopped variant's",
                _rolling_collides_more),
        _check(RT, "rolling", "about 10 % collided without a visible reaction (rolling)", "≈ 10 % (humans)",
                f"share of rolling runs that collide with neither a brake nor a steer response, "
                f"within {pct} of 10 %", _silent_collisions),
    ]


def ca_findings(m) -> list[Finding]:
    """:func:`ca_checks` evaluated on the run measures ``m`` (:func:`ca_measures`)."""
    return evaluate(ca_checks(), m)


# -------------------------------------------------------------------------------------- figures

def plot_ca(out) -> list:
    """The report's figures in ``out/figures/``: lead-vehicle braking against the time gap, and the
    per-scenario figures of :mod:`..plot` for the incursion and the right-turn conflict."""
    out = Path(out)
    traces, summary = load_batch(out)
    fig_dir = make_directory(out / FIGURES_DIR, "plot")
    finished = summary[summary.outcome != FAILED]
    written = []
    m = ca_measures(traces[traces.run_id.isin(finished.run_id)], finished)
    lvb = m[m.scenario == LVB] if len(m) else m
    if len(lvb):
        panels = [("brake_rt", "brake response time (s)"), ("collided", "collision rate"),
                  ("peak_arousal", "peak arousal_norm"), ("min_valence", "min valence V")]
        panels = [p for p in panels if p[0] in lvb and lvb[p[0]].notna().any()]
        fig = _figure(8.5, 2.2 * len(panels) + 0.6)
        axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True, squeeze=False).ravel())
        for ax, (column, ylabel) in zip(axes, panels):
            for speed, g in lvb.groupby("speed"):
                med = g.groupby("thw")[column].agg(lambda s: s.astype(float).median()
                                                   if column != "collided" else s.mean())
                ax.plot(med.index, med.to_numpy(float), "o-", ms=4, label=f"{speed:g} m/s")
            ax.set_ylabel(ylabel, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3, lw=0.5)
        axes[-1].set_xlabel("initial time gap (s)", fontsize=8)
        axes[0].legend(fontsize=7, title="initial speed", title_fontsize=7)
        fig.suptitle(f"{LVB}: medians over runs per condition (collision rate: mean)", fontsize=10)
        written.append(_save(fig, fig_dir / f"{LVB}_by_time_gap.png"))
    for scenario in (LI, RT):
        runs = labelled(finished[finished.scenario == scenario])
        if not len(runs):
            continue
        tr = traces[traces.run_id.isin(runs.run_id)]
        written += plot_scenario(out, scenario, tr, runs, fig_dir)
    return written


# --------------------------------------------------------------------------------------- report

def _rt_cell(series) -> str:
    s = series.dropna()
    return f"{s.median():.2f} ({len(s)})" if len(s) else "–"


def _emotion_rows(m):
    """(scenario, group, runs) groups of the emotion section: lead braking by time gap, the other
    scenarios by variant."""
    rows = [(LVB, f"time gap {thw:g} s", g) for thw, g in m[m.scenario == LVB].groupby("thw")]
    for (scenario, label), g in m.groupby(["scenario", "label"], sort=False):
        if scenario != LVB:
            rows.append((scenario, label, g))
    return rows


def write_ca_report(out, wall_seconds: float | None = None, command: str | None = None,
                    resumed: int = 0) -> Path:
    """Write ``out/report.md`` from the batch in ``out``; returns its path."""
    out = Path(out)
    traces, summary, state, finished = load_finished(out)
    m = ca_measures(traces, finished)
    runs = {s: n for s, n in summary.groupby("scenario", sort=False).size().items()}
    lines = header("Reproduction report: collision avoidance",
                   "The experiment of Schumann et al., \"Active inference as a model of collision "
                   "avoidance behavior in human drivers\" (`docs/scenarios.md`), generated by "
                   "`aif-sumo reproduce --paper collision-avoidance` from the run outputs in this "
                   "directory (`summary.csv`, `traces.csv`); every number below is measured from "
                   "them.", summary, state, runs, command, wall_seconds, resumed)
    lines += ["", "Responses: a brake response is the first planning step after the stimulus "
              f"onset with `ego_accel` < {BRAKE_ACCEL:g} m/s², a steer response the first with "
              f"`|ego_delta|` ≥ {STEER_RESPONSE:g} rad; a response time is counted from the stimulus "
              "onset, the last planning step before the other vehicle's speed or heading first "
              "changes (one planning step of resolution).", ""]
    lines += findings_section(ca_findings(m) if len(m) else [], "No finished runs.", with_paper=True)
    lines += ["## Outcomes", "", outcome_table(labelled(summary)), ""]
    lines += (_braking_section(m) + _deposit_section(m) + _responses_section(m)
              + _emotion_section(m))
    return write_markdown(out, lines + figure_section(out))


def _within(value: float, span: tuple[float, float], tolerance: float) -> bool:
    return span[0] - tolerance <= value <= span[1] + tolerance


def _span(span: tuple[float, float], digits: int = 3) -> str:
    lo, hi = span
    return f"{lo:.{digits}g}" if lo == hi else f"{lo:.{digits}g}–{hi:.{digits}g}"


@dataclass(frozen=True)
class DepositColumn:
    """A column of the lead-braking comparison with the deposit: ``deposit(speed, gap)`` is the
    deposit's ``(lo, hi)`` or None, ``ours(runs)`` our value over a condition's runs, and
    ``holds(ours, deposit)`` whether ours is within ``tolerance`` (its text, "within ± 0.15";
    ``note`` says why where the tolerance is not the column's usual one)."""

    name: str
    deposit: Callable
    ours: Callable
    holds: Callable
    tolerance: str
    note: str = ""


def deposit_columns() -> list[DepositColumn]:
    """The columns of :func:`deposit_comparison`, in the report's order."""
    def share(name):
        return lambda g: float((g.strategy == name).mean())

    def deposit_share(name):
        return lambda v, gap: ca_deposit.LEAD_BRAKING[(v, gap)][name]

    def rate(name):
        return DepositColumn(name, deposit_share(name), share(name),
                             lambda ours, dep: _within(ours, dep, RATE_TOLERANCE),
                             f"within ± {RATE_TOLERANCE:g}")
    rt = ca_deposit.BRAKE_RESPONSE
    return [rate("collision"),
            DepositColumn("left the road", deposit_share("left the road"), share("left the road"),
                          lambda ours, dep: ours <= ROAD_DEPARTURE_LIMIT,
                          f"at most {ROAD_DEPARTURE_LIMIT:g}",
                          "whatever the deposit's: its departures at 25 m/s are that model's "
                          "fault, not a target"),
            rate("lane change"), rate("brake only"), rate("brake + steer"),
            DepositColumn("brake response (s)",
                          lambda v, gap: (rt[(v, gap)],) * 2 if (v, gap) in rt else None,
                          lambda g: median(g.brake_rt),
                          lambda ours, dep: not math.isnan(ours)
                          and _within(ours, dep, DEPOSIT_RT_TOLERANCE),
                          f"within ± {DEPOSIT_RT_TOLERANCE:g} s",
                          "the deposit gives it at gaps 0.5, 1.5, 2.5 and 3.5 s only")]


def deposit_comparison(m) -> list[dict]:
    """One dict per lead-braking condition of the deposit (``ca_deposit.LEAD_BRAKING``, by speed
    and gap): ``speed``, ``thw``, ``runs`` (ours), ``other`` (our share of the strategies the
    deposit has not) and per :func:`deposit_columns` name ``(deposit, ours, holds)``, ``holds``
    None where the deposit gives no value or we have no runs."""
    lvb = m[m.scenario == LVB] if len(m) else m
    rows = []
    for v, gap in sorted(ca_deposit.LEAD_BRAKING):
        g = lvb[np.isclose(lvb.speed, v) & np.isclose(lvb.thw, gap)] if len(lvb) else lvb
        row = {"speed": v, "thw": gap, "runs": len(g),
               "other": float(g.strategy.isin(OTHER_STRATEGIES).mean()) if len(g) else math.nan}
        for col in deposit_columns():
            dep = col.deposit(v, gap)
            value = col.ours(g) if len(g) else math.nan
            row[col.name] = (dep, value, None if dep is None or not len(g)
                             else bool(col.holds(value, dep)))
        rows.append(row)
    return rows


def _deposit_cell(dep, value, holds, digits=2) -> str:
    if dep is None:
        return "– / " + fmt(value, digits)
    ours = "none" if math.isnan(value) else fmt(value, digits)
    return f"{_span(dep)} / {ours}" + (" **no**" if holds is False else "")


def _deposit_section(m) -> list[str]:
    """"Against the published model's own runs": the lead-braking conditions, the incursion and
    the right-turn conflict beside the deposit's figures (``ca_deposit``)."""
    lines = ["## Against the published model's own runs", "",
             "The deposit: the authors' simulation runs (OSF project gs4bu, 32 seeds per "
             "lead-braking condition) as re-analysed by a public replication "
             "(`docs/reproduction-collision-avoidance.md`). They are that model's outputs, not "
             "human data. Each cell is the deposit's value (a range where it gives one for "
             "several gaps) / ours; **no** where ours is outside the tolerance.", ""]
    lvb = m[m.scenario == LVB] if len(m) else m
    if len(lvb) and "strategy" in lvb:
        columns = deposit_columns()
        compared = deposit_comparison(m)
        lines += ["### Lead-vehicle braking", "",
                  "Shares of the runs by strategy (`docs/reproduction-collision-avoidance.md`, "
                  "Strategies), each run one; `other`: our runs that neither changed lanes nor "
                  "braked (steer only, or no response), a strategy the deposit has not. Brake "
                  f"response: the median over the runs with one (ego_accel < {BRAKE_ACCEL:g} "
                  "m/s² after the lead's brake onset).", "",
                  "Tolerances: " + "; ".join(f"{c.name} {c.tolerance}" + (f" ({c.note})" if c.note
                                                                          else "")
                                             for c in columns) + ".", ""]
        rows = [[f"{r['speed']:g}", f"{r['thw']:g}", str(r["runs"])]
                + [_deposit_cell(*r[c.name]) for c in columns] + [fmt(r["other"])]
                for r in compared if r["runs"]]
        lines += [table(["v0 (m/s)", "gap (s)", "runs"] + [c.name for c in columns]
                        + ["other (ours)"], rows), ""]
        for c in columns:
            judged = [r[c.name][2] for r in compared if r[c.name][2] is not None]
            lines.append(f"- {c.name}: {sum(judged)} of {len(judged)} conditions {c.tolerance}")
        lines += ["", _all_runs_line(lvb), ""]
    lines += _incursion_rows(m) + _release_rows(m)
    return lines


def _all_runs_line(lvb) -> str:
    """The brake response and the collisions over all the lead-braking runs, beside the
    deposit's over its 896 (no tolerance: a batch of some conditions is not its mix)."""
    med, q25, q75 = ca_deposit.ALL_LEAD_BRAKING["brake_rt"]
    rts = lvb.brake_rt.dropna()
    ours = (f"median {rts.median():.2f} s (quartiles {rts.quantile(0.25):.2f}–"
            f"{rts.quantile(0.75):.2f} s, {len(rts)} of {len(lvb)} runs)" if len(rts) else
            f"none in {len(lvb)} runs")
    return (f"Over all lead-braking runs, the brake response: deposit median {med:.2f} s "
            f"(quartiles {q25:.2f}–{q75:.2f} s), ours {ours}; collisions: deposit "
            f"{100 * ca_deposit.ALL_LEAD_BRAKING['collision']:.1f} %, ours "
            f"{100 * float((lvb.strategy == 'collision').mean()):.1f} %.")


def _incursion_rows(m) -> list[str]:
    li = m[m.scenario == LI] if len(m) else m
    if not len(li):
        return []
    rows = []
    for label in INCURSION_ORDER:
        dep = ca_deposit.INCURSION[label]
        if dep["collision"] is not None:
            text, holds = _rate(label, dep["collision"])(li)
            rows.append([label, "collision rate", f"{100 * dep['collision']:.1f} % (1,000 CEM "
                         f"samples: {100 * dep['collision_1000']:.1f} %)",
                         f"± {100 * RATE_TOLERANCE:g} points", text,
                         verdict(holds)])
        if dep["swerve"] is not None:
            text, holds = _swerve(label, dep["swerve"])(li)
            rows.append([label, "side of the swerves", dep["swerve"],
                         f"more than {MAJORITY:.0%} of the steer responses", text,
                         verdict(holds)])
    return ["### Lateral incursion", "",
            table(["variant", "measure", "deposit", "tolerance", "ours", "holds"], rows), ""]


def _release_rows(m) -> list[str]:
    rt = m[m.scenario == RT] if len(m) else m
    if not len(rt) or "release_tta" not in rt:
        return []
    rows = []
    for label, dep in ca_deposit.INTERSECTION.items():
        g = _by(rt, label)
        if not len(g):
            continue
        for column, what, unit, tol in RELEASE_COLUMNS:
            med = median(g[column])
            holds = None if math.isnan(med) else _within(med, dep[column], tol)
            rows.append([label, f"{what} ({unit})", _span(dep[column]), f"± {tol:g}",
                         f"median {fmt(med)} ({int(g[column].notna().sum())} runs)",
                         verdict(holds)])
    return ["### Right-turn conflict", "",
            "The scenario's set-up beside the deposit's (the choices of `docs/scenarios.md` set "
            "ours). The deposit's model has median reaction times within 0.2 s of the humans' "
            "(not given here), its spread smaller than theirs.", "",
            table(["variant", "measure", "deposit", "tolerance", "ours", "holds"], rows), ""]


def _braking_section(m) -> list[str]:
    """Lead-vehicle braking: the median brake response time and the collisions per condition."""
    lvb = m[m.scenario == LVB] if len(m) else m
    if not len(lvb):
        return []
    gaps = sorted(lvb.thw.dropna().unique())
    rows = []
    for speed, g in lvb.groupby("speed"):
        cells = []
        for gap in gaps:
            c = g[np.isclose(g.thw, gap)]
            cells.append(f"{_rt_cell(c.brake_rt)} / {int(c.collided.sum())} of {len(c)}"
                         if len(c) else "")
        rows.append([f"{speed:g} m/s"] + cells)
    return ["## Lead-vehicle braking: response times and collisions", "",
            "Median brake response time in s (runs with a response) / collisions of runs, "
            "per initial speed (rows) and time gap (columns).", "",
            table(["speed"] + [f"{gap:g} s" for gap in gaps], rows), ""]


def _responses_section(m) -> list[str]:
    """The incursion and the right-turn conflict: response times and directions per variant."""
    other = m[m.scenario != LVB] if len(m) else m
    if not len(other):
        return []
    return ["## Lateral incursion and right-turn conflict: responses", "",
            "Median response times in s from the stimulus onset (runs with that response).", "",
            table(["scenario", "variant", "runs", "onset (s)", "brake", "steer", "steer left",
                   "steer right", "collisions", "collisions without a response"],
                  [[s, lab, str(len(g)), fmt(median(g.onset)), _rt_cell(g.brake_rt),
                    _rt_cell(g.steer_rt), str(int((g.steer_dir == "left").sum())),
                    str(int((g.steer_dir == "right").sum())), str(int(g.collided.sum())),
                    str(int((g.collided & g.response_rt.isna()).sum()))]
                   for (s, lab), g in other.groupby(["scenario", "label"], sort=False)]), ""]


def _emotion_section(m) -> list[str]:
    """The emotions of each group of runs (:func:`_emotion_rows`): peak arousal, minimum
    valence, the labels' stability (:func:`~..findings.stability_cells`) and the labels
    (:func:`~..findings.label_cells`)."""
    lines = ["## Emotions", "",
             "No published paper reports these: the emotion model of `docs/emotion.md` run on the "
             "collision-avoidance scenarios. Median over runs of the run's peak `arousal_norm` and "
             "minimum valence (`min_valence` of the summary), the label's stability (its changes "
             "per run and per simulated minute, medians over runs, and the share of runs with at "
             f"most {STABLE_CHANGES} changes: `docs/emotion.md`, Label stability), the share of "
             "runs that visit each circumplex label, and the most common label sequence "
             "(consecutive repeats merged).", ""]
    if not (len(m) and "peak_arousal" in m and m.labels.map(len).any()):
        return lines + ["No emotion in the traces (the controller does not compute it).", ""]
    rows = [[scenario, group, str(len(g)), fmt(median(g.peak_arousal)),
             fmt(median(g.min_valence) if "min_valence" in g else math.nan, 1)]
            + stability_cells(g) + label_cells(g.labels)
            for scenario, group, g in _emotion_rows(m)]
    return lines + [table(["scenario", "runs", "n", "peak arousal", "min valence"]
                          + STABILITY_COLUMNS + LABEL_COLUMNS, rows), ""]
