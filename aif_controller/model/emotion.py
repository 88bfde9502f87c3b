"""Valence, arousal and their place on the circumplex of affect.

Pure numpy functions named after the paper's quantities, plus ``ValenceTracker``, the one piece of
state the emotion model needs: the predicted pragmatic values of the last ``N`` chosen policies.

Sign conventions. ``g_prag`` is a log preference in residual form: its maximum is 0 and worse
states are more negative. It is a value per planning step, so dividing a sum of ``g_prag`` by the
time it spans (``H_N * dt``) gives valence in units of 1/s. Positive valence means the present
turned out better than the recent plans expected.

Indexing. A prediction array of a policy chosen at absolute step ``s`` has shape ``(H,)`` and its
entry ``k`` is the prediction for absolute step ``s + 1 + k`` (``k = 0 .. H-1``).

See ``docs/emotion.md`` for every equation, how it relates to the paper and the trace columns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .ranges import param, span

LN2 = math.log(2.0)
LABELS = ("happy", "excited", "alert", "angry", "sad", "depressed", "calm", "relaxed")


@dataclass(frozen=True)
class EmotionParams:
    """Parameters of the emotion model.

    ``emotion_window``: N, the number of past chosen policies whose predictions form the expected
    value ``V^E``; needs ``1 <= N <= horizon``.

    ``valence_scale``: ``V_scale`` (1/s) in ``x = tanh(V / V_scale)``. Comfort terms (a speed error
    of 1 m/s held over the horizon) move ``V`` by about 10 /s, a looming collision
    (``g_C * severity`` of -2000 .. -10000, counted once per particle, spread over
    ``H_N * dt = 5.2 s``) by about 400 .. 2000 /s, the relief of a small collision probability
    fading (the compliant lateral incursion) by about 170 /s. With 500 /s the first stays near
    neutral (|x| ~ 0.02) and the relief shows (x ~ 0.33); a certain collision saturates
    (docs/emotion.md).

    ``labels``: the eight octant names, starting at 0 deg (positive valence, neutral arousal) and
    going counter-clockwise in 45 deg steps.
    """

    emotion_window: int = param(5, span(1, 149), "policies",
                                "N, the past chosen policies whose predictions form V^E")
    valence_scale: float = param(500.0, span(0, 1e12, True), "1/s",
                                 "V_scale in the valence x = tanh(V / V_scale)")
    labels: tuple[str, ...] = param(LABELS, None, "names",
                                    "the eight octants' names, from 0 deg on")

    def __post_init__(self):
        if int(self.emotion_window) != self.emotion_window or self.emotion_window < 1:
            raise ValueError(f"emotion_window must be an integer >= 1, got {self.emotion_window!r}")
        if not (math.isfinite(self.valence_scale) and self.valence_scale > 0):
            raise ValueError(f"valence_scale must be a finite number > 0, got {self.valence_scale!r}")
        if len(self.labels) != 8:
            raise ValueError(f"labels must name the 8 octants, got {len(self.labels)}")


def _result(value, scalar):
    return float(value) if scalar else value


def binary_entropy(p):
    """Binary entropy ``H(p) = -(p ln p + (1 - p) ln(1 - p))`` in nats.

    ``p``: probability, scalar or array of any shape, each in [0, 1]. Uses ``0 ln 0 = 0``, so
    ``H(0) = H(1) = 0`` without warnings; ``H(0.5) = ln 2`` is the maximum. Returns a float for a
    scalar input, else an array of the same shape. Raises ``ValueError`` outside [0, 1] or on NaN.
    """
    scalar = np.ndim(p) == 0
    p = np.asarray(p, dtype=float)
    if not np.all((p >= 0.0) & (p <= 1.0)):
        raise ValueError("binary_entropy: every probability must lie in [0, 1]")
    q = 1.0 - p
    h = -(np.where(p > 0.0, p * np.log(np.where(p > 0.0, p, 1.0)), 0.0)
          + np.where(q > 0.0, q * np.log(np.where(q > 0.0, q, 1.0)), 0.0))
    return _result(np.maximum(h, 0.0), scalar)


def arousal(p_coll):
    """Arousal from the predicted collision probability: ``(A, A_norm)``.

    ``A = H(p) / 2`` as printed in the paper, in [0, ln(2) / 2] (nats); ``A_norm = H(p) / ln 2`` in
    [0, 1], the form the circumplex uses. ``p_coll``: scalar or array in [0, 1]; both outputs have
    its shape (floats for a scalar).
    """
    scalar = np.ndim(p_coll) == 0
    h = np.asarray(binary_entropy(p_coll), dtype=float)
    a = 0.5 * h
    a_norm = np.clip(h / LN2, 0.0, 1.0)
    return _result(a, scalar), _result(a_norm, scalar)


def collision_probability(weights, collides):
    """Predicted collision probability ``p_coll = sum_i w_i max_tau 1_coll[i, tau]``.

    ``weights``: (P,) particle weights, non-negative, summing to 1. ``collides``: (..., P, H) bool,
    whether particle ``i`` overlaps the ego at predicted step ``tau = t+1 .. t+H`` under the chosen
    policy. A particle counts once however many of its steps collide. Returns a float in [0, 1] for
    a (P, H) input, else an array of shape (...) (e.g. one value per candidate policy).
    """
    w = np.asarray(weights, dtype=float)
    c = np.asarray(collides, dtype=bool)
    if w.ndim != 1 or c.ndim < 2 or c.shape[-2] != w.shape[0]:
        raise ValueError(f"collision_probability: weights (P,) and collides (..., P, H) expected, "
                         f"got {w.shape} and {c.shape}")
    if np.any(w < 0.0) or abs(w.sum() - 1.0) > 1e-6:
        raise ValueError("collision_probability: weights must be non-negative and sum to 1")
    p = np.clip(c.any(axis=-1) @ w, 0.0, 1.0)
    return _result(p, c.ndim == 2)


def octant_index(angle_deg):
    """Index 0..7 of the nearest octant centre ``45 k`` deg to ``angle_deg`` (any real, degrees).

    Tie rule: an angle exactly on a boundary ``22.5 + 45 k`` belongs to the octant
    counter-clockwise of it (``22.5 -> 1``, ``337.5 -> 0``), i.e. ``floor((angle + 22.5) / 45) mod 8``.
    Returns an int for a scalar, else an int array.
    """
    scalar = np.ndim(angle_deg) == 0
    idx = np.mod(np.floor((np.asarray(angle_deg, dtype=float) + 22.5) / 45.0), 8).astype(int)
    return int(idx) if scalar else idx


def circumplex(valence, arousal_norm, valence_scale, labels=LABELS):
    """Place ``(valence, arousal_norm)`` on the circumplex: ``(x, y, angle_deg, label)``.

    ``x = tanh(V / V_scale)`` in (-1, 1), positive = pleasant; ``y = 2 A_norm - 1`` in [-1, 1],
    positive = aroused; ``angle_deg = atan2(y, x)`` in degrees on [0, 360), counter-clockwise from
    the positive valence axis; ``label`` = the nearest octant of ``labels`` (see ``octant_index``
    for the tie rule). At the origin ``atan2(0, 0) = 0``, so the label is ``labels[0]``.

    ``valence`` (1/s) and ``arousal_norm`` broadcast; ``valence_scale`` (1/s) > 0. Scalars give
    floats and a str, arrays give arrays (labels as an object array).
    """
    scalar = np.ndim(valence) == 0 and np.ndim(arousal_norm) == 0
    if not valence_scale > 0:
        raise ValueError(f"circumplex: valence_scale must be > 0, got {valence_scale!r}")
    x = np.tanh(np.asarray(valence, dtype=float) / valence_scale)
    y = 2.0 * np.asarray(arousal_norm, dtype=float) - 1.0
    x, y = np.broadcast_arrays(x, y)
    angle = np.mod(np.degrees(np.arctan2(y, x)), 360.0)
    # A tiny negative angle wraps to 360 - eps, which rounds to exactly 360.0.
    angle = np.where(angle >= 360.0, 0.0, angle)
    idx = octant_index(angle)
    names = np.asarray(labels, dtype=object)[idx]
    if scalar:
        return float(x), float(y), float(angle), str(names)
    return x, y, angle, names


def kinematic_arousal(cov):
    """Differential entropy of a Gaussian approximation of the belief, in nats.

    ``0.5 ln det(2 pi e cov) = 0.5 (d ln(2 pi e) + ln det cov)``. ``cov``: (..., d, d) symmetric
    positive semi-definite covariance of the belief's state (SI units of the state components;
    the value depends on them through ``ln det cov``). Returns a float for a (d, d) input, else an
    array (...). A singular covariance (a collapsed belief) gives ``-inf``; an indefinite or
    non-finite one raises ``ValueError``. Reported for comparison only: it is not the arousal the
    circumplex uses (see docs/emotion.md).
    """
    c = np.asarray(cov, dtype=float)
    if c.ndim < 2 or c.shape[-1] != c.shape[-2] or c.shape[-1] == 0:
        raise ValueError(f"kinematic_arousal: cov must be (..., d, d), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("kinematic_arousal: cov must be finite")
    d = c.shape[-1]
    c = 0.5 * (c + np.swapaxes(c, -1, -2))
    eig = np.linalg.eigvalsh(c)
    tol = 1e-12 * np.maximum(np.abs(eig).max(axis=-1), 1e-300)
    if np.any(eig.min(axis=-1) < -tol):
        raise ValueError("kinematic_arousal: cov must be positive semi-definite")
    with np.errstate(divide="ignore"):
        logdet = np.where(eig.min(axis=-1) > 0.0,
                          np.sum(np.log(np.where(eig > 0.0, eig, 1.0)), axis=-1), -np.inf)
    h = 0.5 * (d * math.log(2.0 * math.pi * math.e) + logdet)
    return _result(h, c.ndim == 2)


def common_horizon(step: int, horizon: int, window: int) -> range:
    """The common horizon ``T = {t, ..., t + H - N}`` (absolute steps), ``|T| = H_N = H - N + 1``."""
    return range(step, step + horizon - window + 1)


class ValenceTracker:
    """Windowed valence ``V_t = V^A_t - V^E_t`` of the paper, from a history of chosen policies.

    Holds, keyed by absolute step ``s``, the ``(H,)`` predicted ``g_prag`` of the policy chosen at
    ``s`` (entry ``k`` predicts step ``s + 1 + k``), for the last ``N`` steps. At step ``t``, with
    ``T = {t, ..., t + H - N}`` and ``H_N = H - N + 1``:

        V^E_t = 1 / (N H_N dt) sum_{n=1..N} sum_{tau in T} g_prag(q~_{t-n}(s_tau))
              = 1 / (N H_N dt) sum_n sum_{k = n-1 .. n-1+H-N} history[t-n][k]
        V^A_t = 1 / (H_N dt) (g_prag(q(s_t)) + sum_{tau in T \\ {t}} g_prag(q~_R(s_tau)))
              = 1 / (H_N dt) (g_prag_now + sum_{k = 0 .. H-N-1} g_prag_reference[k])
        V_t   = V^A_t - V^E_t
        V^1_t = g_prag_now - history[t-1][0]        (one-step valence, not divided by dt)

    Policy ``t-n`` predicted steps ``t-n+1 .. t-n+H``, which contain all of ``T`` for every
    ``n <= N``. ``V^E_t`` is computed before the policy chosen at ``t`` enters the history.

    Worked example, ``H = 4``, ``N = 2``, ``dt = 0.5 s``, at ``t = 5``: ``T = {5, 6, 7}``,
    ``H_N = 3``. Policy 4 predicted steps 5..8 and contributes entries k = 0, 1, 2 (steps 5, 6, 7;
    step 8 dropped). Policy 3 predicted steps 4..7 and contributes k = 1, 2, 3 (steps 5, 6, 7;
    step 4 dropped). ``V^E_5 = (sum of those six values) / (2 * 3 * 0.5)``. The reference policy
    at 5 predicts steps 6..9; its entries k = 0, 1 (steps 6, 7) join ``g_prag_now`` (step 5):
    ``V^A_5 = (g_prag_now + ref[0] + ref[1]) / (3 * 0.5)``. ``V^1_5 = g_prag_now - history[4][0]``.

    Start-up rule: with ``1 <= n < N`` of the policies ``t-1 .. t-N`` in the history, ``V^E``
    averages the ``n`` there are (divides by ``n`` instead of ``N``), still over the same ``T``.
    With none (``t = 0``, or after a gap of more than ``N`` steps), ``V^E := V^A`` so ``V = 0``,
    and ``V^1 = 0`` whenever policy ``t-1`` is missing: nothing was expected, so nothing can
    disappoint.
    """

    def __init__(self, params: EmotionParams, horizon: int, dt: float):
        if int(horizon) != horizon or not params.emotion_window <= horizon:
            raise ValueError(f"ValenceTracker: horizon must be an integer >= emotion_window "
                             f"({params.emotion_window}), got {horizon!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"ValenceTracker: dt must be > 0, got {dt!r}")
        self.params = params
        self.horizon = int(horizon)
        self.dt = float(dt)
        self.window = int(params.emotion_window)
        self.h_n = self.horizon - self.window + 1
        self._history: dict[int, np.ndarray] = {}
        self._last_step: int | None = None

    @property
    def history(self) -> dict[int, np.ndarray]:
        """Copy of the stored predictions, ``{absolute step s: (H,) g_prag for s+1 .. s+H}``."""
        return {s: g.copy() for s, g in self._history.items()}

    def reset(self) -> None:
        self._history.clear()
        self._last_step = None

    def _vector(self, name, g):
        g = np.array(g, dtype=float)
        if g.shape != (self.horizon,):
            raise ValueError(f"ValenceTracker.update: {name} must have shape ({self.horizon},), "
                             f"got {g.shape}")
        if not np.all(np.isfinite(g)):
            raise ValueError(f"ValenceTracker.update: {name} must be finite")
        return g

    def update(self, step: int, g_prag_now: float, g_prag_reference, g_prag_chosen) -> dict:
        """Valence at absolute planning step ``step`` (t); then store the chosen policy.

        ``g_prag_now``: ``g_prag(q(s_t))`` of the current belief and ego state. ``g_prag_reference``:
        (H,) predicted ``g_prag`` of the reference policy in effect at t (before any replan), steps
        t+1 .. t+H. ``g_prag_chosen``: (H,) predicted ``g_prag`` of the chosen policy ``pi*_t``,
        steps t+1 .. t+H. Steps must increase from call to call.

        Returns floats ``{"valence", "valence_actual", "valence_expected"}`` in 1/s and
        ``"valence_onestep"`` in ``g_prag`` units (per step, undivided).
        """
        step = int(step)
        if self._last_step is not None and step <= self._last_step:
            raise ValueError(f"ValenceTracker.update: step {step} does not follow {self._last_step}")
        g_now = float(g_prag_now)
        if not math.isfinite(g_now):
            raise ValueError("ValenceTracker.update: g_prag_now must be finite")
        ref = self._vector("g_prag_reference", g_prag_reference)
        chosen = self._vector("g_prag_chosen", g_prag_chosen)

        h, n_win, span = self.horizon, self.window, self.h_n * self.dt
        v_actual = (g_now + ref[:h - n_win].sum()) / span

        past = [(n, self._history[step - n]) for n in range(1, n_win + 1)
                if step - n in self._history]
        if past:
            total = sum(g[n - 1:n - 1 + self.h_n].sum() for n, g in past)
            v_expected = total / (len(past) * span)
        else:
            v_expected = v_actual
        prev = self._history.get(step - 1)
        v_onestep = g_now - prev[0] if prev is not None else 0.0

        self._history[step] = chosen
        for s in [s for s in self._history if s <= step - n_win]:
            del self._history[s]
        self._last_step = step
        return {"valence": float(v_actual - v_expected),
                "valence_actual": float(v_actual),
                "valence_expected": float(v_expected),
                "valence_onestep": float(v_onestep)}
