"""Plant plausible bugs in the model, one at a time, and show that the tests catch each.

    python benchmarks/mutations.py [--only NAME ...] [--baseline] [--keep]

Each mutation is located by a source snippet that must occur exactly once in the whole
``aif_controller/`` tree (the files may move; the snippet does not), replaced in a temporary
copy of the repository, and the fast tests that guard its concept are run against the copy
(``PYTHONPATH`` pointing at it). numba's cache is removed from the copy for every mutant, since
it does not notice a changed callee in another file, so every mutant compiles its kernels
afresh (a minute or two). A mutant is caught when a selected test fails on an assertion (a
failure by another exception is an error). The table printed at
the end lists every mutation with its verdict; the exit status is 1 if one was not caught
(or a snippet was not found exactly once, which is reported before anything runs).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "aif_controller"
REF = "tests/test_against_reference.py"


@dataclass(frozen=True)
class Mutation:
    name: str
    concept: str
    snippet: str
    replacement: str
    tests: tuple[str, ...]


MUTATIONS = [
    Mutation("segment-arc-half", "shared helper: the lane's arcs",
             "np.where(has_p, 0.5 * wrap_angle(h - road.seg_heading[prv]), 0.0)",
             "np.where(has_p, 0.4 * wrap_angle(h - road.seg_heading[prv]), 0.0)",
             (f"{REF}::test_ego_terms_are_the_reference",
              f"{REF}::test_route_following_is_the_reference")),
    Mutation("road-foot-clamp", "shared helper: the road's point-to-segment foot",
             "    t = np.clip(proj, 0.0, length)\n",
             "    t = np.clip(proj, 0.0, None)\n",
             (f"{REF}::test_lane_frame_is_the_reference",)),
    Mutation("slip-angle", "shared helper: the slip angle of every kernel's step",
             "return math.atan(math.tan(d) * 0.5)",
             "return math.atan(math.tan(d) * 0.55)",
             (f"{REF}::test_rollout_is_the_bicycle_step",)),
    Mutation("lane-foot-clamp", "shared helper: the kernels' lane frame (frame.lane_foot)",
             "    t = min(max(proj, 0.0), length)\n",
             "    t = max(proj, 0.0)\n",
             (f"{REF}::test_state_compliance_is_the_reference",
              f"{REF}::test_ego_terms_are_the_reference")),
    Mutation("lane-footprint", "norms: the footprint across the lane",
             "across = 0.5 * length * abs(sin_rel) + 0.5 * width * abs(cos_rel)",
             "across = 0.5 * length * abs(sin_rel) + 0.4 * width * abs(cos_rel)",
             (f"{REF}::test_state_compliance_is_the_reference",)),
    Mutation("row-gap-sign", "norms: the right-of-way gap",
             "    return stop_s - (s + 0.5 * length)\n",
             "    return stop_s - (s - 0.5 * length)\n",
             (f"{REF}::test_state_compliance_is_the_reference",)),
    Mutation("predict-horizon", "prediction: the horizon loop",
             "        if k + 1 < horizon:\n            _draw(st, z, u)",
             "        if k + 2 < horizon:\n            _draw(st, z, u)",
             (f"{REF}::test_predict_is_the_reference",)),
    Mutation("pcg64-double", "prediction: the PCG64 copy",
             "_TO_DOUBLE = 1.0 / 9007199254740992.0",
             "_TO_DOUBLE = 1.0 / 9007199254740991.0",
             (f"{REF}::test_compiled_generator_draws_numpys_numbers",)),
    Mutation("grip-limit", "kinematics: the tyres' grip",
             "            t_max = 2.0 * g / math.sqrt(1.0 - g * g)",
             "            t_max = 2.0 * g / math.sqrt(1.0 - g)",
             (f"{REF}::test_rollout_is_the_bicycle_step",)),
    Mutation("motor-jerk", "motor: the jerk limit",
             "aj = min(max(a_cmd[k], a - da), a + da)",
             "aj = min(max(a_cmd[k], a - da), a + 1.1 * da)",
             (f"{REF}::test_motor_filter_is_the_reference",)),
    Mutation("collision-half-width", "collision: the other's box",
             "hlb, hwb = 0.5 * length, 0.5 * width",
             "hlb, hwb = 0.5 * length, 0.45 * width",
             (f"{REF}::test_collision_terms_are_the_reference",)),
    Mutation("safety-stopping", "safety: the ego's stopping distance",
             "ego_stop = ve * np.float32(tr) + ve * ve / np.float32(2.0 * b)",
             "ego_stop = ve * np.float32(tr) + ve * ve / np.float32(b)",
             (f"{REF}::test_safety_deficits_are_every_pair",)),
    Mutation("huber-knee", "preferences: the Huber residual",
             "return -(x * x if x <= q else 2.0 * q * x - q * q) / sigma2",
             "return -(x * x if x <= q else 2.0 * q * x + q * q) / sigma2",
             (f"{REF}::test_ego_terms_are_the_reference",)),
    Mutation("route-damping", "route following: the heading correction",
             "- 2.0 * track_freq * psi",
             "- 1.8 * track_freq * psi",
             (f"{REF}::test_route_following_is_the_reference",)),
    Mutation("cem-elites", "search: the CEM elite count",
             "    n = min(n_elites, s)",
             "    n = min(n_elites - 1, s)",
             (f"{REF}::test_cem_search_is_the_reference",)),
    Mutation("efe-epistemic-sign", "search: the EFE's epistemic part",
             "row[k] = gp + epistemic_weight * g_epist[i, k]",
             "row[k] = gp - epistemic_weight * g_epist[i, k]",
             (f"{REF}::test_evaluation_is_the_reference",)),
    Mutation("looming-rate", "looming: the visual angle's rate",
             "q = rng * rng + 0.25 * width * width",
             "q = rng * rng + 0.5 * width * width",
             (f"{REF}::test_looming_observation_and_epistemic_value_are_the_reference",)),
    Mutation("collision-running-min", "collision: the running minimum of a predicted crash",
             "            if running:  # the running minimum of the steps before holds, near or not\n"
             "                g[mi, k] += total\n",
             "            pass\n",
             (f"{REF}::test_collision_terms_are_the_reference",)),
    Mutation("inverse-ttc-one-sided", "inverse TTC: only closing faster than preferred costs",
             "                if x > tau_inv:\n",
             "                if True:\n",
             (f"{REF}::test_inverse_ttc_terms_are_the_reference",)),
    Mutation("findings-tolerance", "experiments: the findings' time tolerance",
             "abs(med - target) <= TIME_TOLERANCE\n",
             "abs(med - target) <= 2 * TIME_TOLERANCE\n",
             ("tests/test_report.py::test_findings_on_synthetic_measures",)),
]


def locate(tree: Path, snippet: str) -> Path:
    """The one file of ``tree/aif_controller`` that holds ``snippet``, exactly once."""
    hits = []
    for f in sorted((tree / PACKAGE).rglob("*.py")):
        n = f.read_text().count(snippet)
        hits += [f] * n
    if len(hits) != 1:
        raise SystemExit(f"mutations: error: snippet found {len(hits)} times in {PACKAGE}/ "
                         f"(want exactly once): {snippet!r}")
    return hits[0]


def copy_tree(dst: Path) -> None:
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        ".git", ".venv", "__pycache__", ".pytest_cache", "*.nbi", "*.nbc", "out", "outputs"))


def drop_numba_cache(tree: Path) -> None:
    for pattern in ("*.nbi", "*.nbc"):
        for f in tree.rglob(pattern):
            f.unlink()


def run_tests(tree: Path, tests) -> tuple[str, float, str]:
    """Run ``tests`` in ``tree``: ``(verdict, seconds, pytest's last line)``. A mutant is
    caught when a test fails on an assertion; a failure by another exception (a kernel that no
    longer compiles, say) is reported as an error, not as caught."""
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{tree / 'tests'}",
               PYTHONDONTWRITEBYTECODE="1")
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                        *tests], cwd=tree, env=env, capture_output=True, text=True)
    lines = r.stdout.strip().splitlines()
    last = lines[-1] if lines else ""
    raised = {m.group(1) for m in map(RAISED.match, lines) if m}
    if r.returncode == 0:
        verdict = "NOT CAUGHT"
    elif r.returncode == 1 and raised <= {"AssertionError"}:
        verdict = "caught"
    else:
        verdict = f"error ({', '.join(sorted(raised - {'AssertionError'})) or f'exit {r.returncode}'})"
    return verdict, time.monotonic() - t0, last


#: an exception in pytest's report of a failure
RAISED = re.compile(r"^E\s+(?:[\w.]+\.)?(\w+(?:Error|Exception|Exit))\b")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="run only these mutations (by name)")
    ap.add_argument("--baseline", action="store_true",
                    help="first run every selected test on the unmutated copy (must pass)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copies")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only]
    for m in chosen:  # every snippet first: a moved one fails before anything runs
        locate(ROOT, m.snippet)
    rows = []
    work = Path(tempfile.mkdtemp(prefix="mutants-"))
    try:
        if args.baseline:
            tree = work / "baseline"
            copy_tree(tree)
            tests = sorted({t for m in chosen for t in m.tests})
            verdict, secs, last = run_tests(tree, tests)
            ok = verdict == "NOT CAUGHT"  # nothing fails on the unmutated copy
            print(f"baseline: {'pass' if ok else 'FAIL'} in {secs:.0f} s: {last}", flush=True)
            if not ok:
                return 1
        for m in chosen:
            tree = work / m.name
            copy_tree(tree)
            f = locate(tree, m.snippet)
            f.write_text(f.read_text().replace(m.snippet, m.replacement))
            drop_numba_cache(tree)
            verdict, secs, last = run_tests(tree, m.tests)
            rows.append((m, f.relative_to(tree), verdict, secs, last))
            print(f"{m.name}: {verdict} in {secs:.0f} s ({last})", flush=True)
            if not args.keep:
                shutil.rmtree(tree, ignore_errors=True)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    print()
    print(f"| mutation | concept | file | change | verdict | s |")
    print(f"|---|---|---|---|---|---|")
    for m, path, verdict, secs, _ in rows:
        change = f"`{m.snippet.strip().splitlines()[0]}` → `{m.replacement.strip().splitlines()[0]}`"
        print(f"| {m.name} | {m.concept} | {path} | {change} | {verdict} | {secs:.0f} |")
    return 0 if all(v == "caught" for _, _, v, _, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
