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

:func:`write_ca_report` writes ``report.md``: the outcomes, the response times per condition, each
finding the paper states as a row of :func:`ca_checks` (the paper's statement and number, the
criterion, the measured value, whether it holds), the emotions each scenario produces, figures.
"""
from __future__ import annotations

import fnmatch
import math
import re
import time
from pathlib import Path

import numpy as np

from ...cosim.controllers import check_controller
from ...cosim.outputs import FAILED, make_directory
from ...errors import UserError
from ..batch import EXECUTORS, check_overrides, check_state, execute_specs, is_finished, plan_runs
from ..findings import (BRAKE_ACCEL, LABEL_COLUMNS, MAJORITY, Check, Finding, brakes, evaluate,
                        figure_section, findings_section, first, fmt, header, label_cells,
                        label_sequence, load_finished, median, outcome_table, pct, per_run,
                        plan_rows, scenarios_root, table, write_markdown)
from ..plot import FIGURES_DIR, _figure, _save, load_batch, plot_scenario

PAPER = "collision-avoidance"
LVB, LI, RT = "lead_vehicle_braking", "lateral_incursion", "right_turn_conflict"
#: (scenario directory, variant stems or a glob, runs per condition in the paper)
EXPERIMENT = ((LVB, "v*_thw*", 32), (LI, ("shallow", "medium", "noncompliant"), 64),
              (RT, ("stopped", "rolling"), 96))
#: what the report calls a variant (the steep incursion is the shipped non-compliant one)
VARIANT_LABELS = {(LI, "noncompliant"): "steep"}
INCURSION_ORDER = ("shallow", "medium", "steep")

STEER_RESPONSE = 0.0077  # rad: a steer response is a steering angle of at least this
RT_TOLERANCE = 0.3  # s: "about 1 s" is a median within this of 1 s
RATE_TOLERANCE = 0.15  # a collision rate "as the paper's" is within 15 percentage points of it
SAME_ONSET = 0.5  # s: medians "about the same" lie within this of each other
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
    return m


def labelled(runs):
    """``runs`` (a frame with ``scenario`` and ``variant``) with each variant as the report
    calls it (``VARIANT_LABELS``)."""
    return runs.assign(variant=[VARIANT_LABELS.get((s, v), v)
                                for s, v in zip(runs.scenario, runs.variant)])


def ca_measures(traces, summary):
    """One row per finished run: the summary's columns, the condition (``speed``, ``thw`` of a
    lead-braking run), the report's ``label`` of its variant and :func:`response_measures`."""
    m = per_run(traces, summary, response_measures)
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
    lines += _braking_section(m) + _responses_section(m) + _emotion_section(m)
    return write_markdown(out, lines + figure_section(out))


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
    valence and the labels (:func:`~..findings.label_cells`)."""
    lines = ["## Emotions", "",
             "No published paper reports these: the emotion model of `docs/emotion.md` run on the "
             "collision-avoidance scenarios. Median over runs of the run's peak `arousal_norm` and "
             "minimum valence (`min_valence` of the summary), the share of runs that visit each circumplex label, and the most "
             "common label sequence (consecutive repeats merged).", ""]
    if not (len(m) and "peak_arousal" in m and m.labels.map(len).any()):
        return lines + ["No emotion in the traces (the controller does not compute it).", ""]
    rows = [[scenario, group, str(len(g)), fmt(median(g.peak_arousal)),
             fmt(median(g.min_valence) if "min_valence" in g else math.nan, 1)] + label_cells(g.labels)
            for scenario, group, g in _emotion_rows(m)]
    return lines + [table(["scenario", "runs", "n", "peak arousal", "min valence"] + LABEL_COLUMNS,
                          rows), ""]
