"""Dynamic movement primitives with the goal-robust transformation system (SPEC §8).

Ijspeert, Nakanishi, Hoffmann, Pastor, Schaal, "Dynamical movement primitives: learning attractor
models for motor behaviors", Neural Computation 25(2), 2013; the transformation system of Hoffmann,
Pastor, Park, Schaal, ICRA 2009 and Pastor et al., ICRA 2009, which stays well behaved when the
goal is close to the start or moves.

Notation (per dimension; positions in mm, times in s)::

    x      measured position                       g      goal: the current target
    x₀     start of the motion                     v      internal (scaled) velocity, ẋ = v / τ
    s      phase, s(0) = 1                         τ      duration of the motion
    K, D   stiffness and damping, D = 2√K          α_s    phase decay
    ψ_i    basis functions of the phase            w_i    forcing weights, (B, 2)

    canonical system       τ ṡ = −α_s s
    transformation system  τ v̇ = K (g − x) − D v − K (g − x₀) s + K f(s),      τ ẋ = v
    forcing term           f(s) = s Σ_i ψ_i(s) w_i / Σ_i ψ_i(s),   ψ_i(s) = exp(−h_i (s − c_i)²)

The centres ``c_i = exp(−α_s i / (B − 1))`` are spaced evenly in time over ``[0, τ]``, the widths
``h_i = 1 / (c_{i+1} − c_i)²`` come from the spacing. Learning fits, for each demonstration with
``τ = T_j``, ``x₀ = x_j(0)``, ``g = x_j(T_j)``, the target forcing term

    f_target(s) = (τ² ẍ − K (g − x) + D τ ẋ) / K + (g − x₀) s

by ridge regression on the features ``s ψ_i / Σ ψ``. One DMP per demonstration; at ``reset`` the
weights and durations are blended with the start kernel of :mod:`armbench.methods._blend`
(``w = Σ_j β_j w_j``, ``τ = Σ_j β_j T_j``), so a ``Multi_Models`` start follows its own shape.

Reproduction: every ``velocity`` call advances ``s`` exactly and ``v`` by a semi-implicit Euler
step over the time elapsed since the previous call, using the *measured* ``x`` and the current
target as ``g``; the answer is ``v / τ``. The phase keeps decaying after ``τ``, so the system
becomes the critically damped spring ``τ v̇ = K (g − x) − D v`` and settles at the goal.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from armbench.data import Shape, Trajectory
from armbench.methods._blend import BlendedMethod, require_batch
from armbench.methods._numerics import exp_floored
from armbench.methods.base import Positive, register

__all__ = ["DMP"]


@register("dmp")
class DMP(BlendedMethod):
    """Dynamic movement primitive, one per demonstration, blended by start.

    Args:
        n_basis: ``B``, basis functions of the forcing term. 50 resolve the most detailed LASA
            shapes (Snake, WShape, heee); fitting cost is negligible either way.
        stiffness: ``K`` [1] (in the time-scaled system). 156.25 with the default damping is
            Ijspeert et al.'s ``α_z = 25``, ``β_z = α_z / 4``.
        damping: ``D`` [1]; ``None`` for critical damping ``2√K``.
        alpha_s: ``α_s``, phase decay; ``s(τ) = e^{−α_s}``. 4 leaves 2 % of the phase at the
            demonstration's end and lets the goal attractor take over soon after.
        reg: ridge factor of the weight regression, relative to the mean feature energy.
        tail: rest appended to each demonstration for fitting, as a fraction of its duration
            (see :func:`_with_rest_tail`); 0.5 covers the phase down to ``e^{−1.5 α_s}``.
        blend_width: the start kernel's width as a multiple of the start spread ``σ``.

    Attributes (fitted):
        weights: ``w_j``, (J, B, 2) [mm].
        durations: ``T_j``, (J,) [s].
        starts: demonstration starts relative to their ends, (J, 2) [mm].
        width: the kernel width ``σ`` [mm].
    """

    state_keys = ("weights", "durations", "starts", "width")
    bounds: ClassVar[dict[str, Positive]] = {
        "n_basis": Positive(minimum=1, integer=True),
        "stiffness": Positive(),
        "damping": Positive(),
        "alpha_s": Positive(),
        "reg": Positive(or_equal=True),
        "tail": Positive(or_equal=True),
        "blend_width": Positive(),
    }

    def __init__(
        self,
        n_basis: int = 50,
        stiffness: float = 156.25,
        damping: float | None = None,
        alpha_s: float = 4.0,
        reg: float = 1e-8,
        tail: float = 0.5,
        blend_width: float = 1.0,
    ) -> None:
        self._store_hyperparameters(locals())
        self.K = float(stiffness)
        self.D = 2.0 * math.sqrt(self.K) if damping is None else float(damping)
        i = np.arange(n_basis)
        self._c = np.exp(-alpha_s * i / (n_basis - 1))  # (B,) centres in s
        gaps = np.abs(np.diff(self._c)) if n_basis > 1 else np.array([1.0])
        self._h = 1.0 / np.append(gaps, gaps[-1]) ** 2  # (B,)
        self._neg_h = -self._h
        self.weights: np.ndarray | None = None
        self._init_blend()

    # ------------------------------------------------------------------ the model
    def _features(self, s: np.ndarray) -> np.ndarray:
        """``s ψ_i(s) / Σ ψ(s)`` for phases ``s`` of any shape (...,) -> (..., B)."""
        psi = np.exp(-self._h * (s[..., None] - self._c) ** 2)
        return s[..., None] * psi / np.maximum(psi.sum(axis=-1, keepdims=True), 1e-300)

    def fit(self, shape: Shape) -> DMP:
        """Learn one forcing term per demonstration of ``shape``."""
        weights = []
        for demo in shape.demos:
            tau = demo.duration
            t, x, xd, xdd = _with_rest_tail(demo, self.tail)
            g, x0 = demo.end, demo.start
            s = np.exp(-self.alpha_s * t / tau)  # (N',)
            f = (tau**2 * xdd - self.K * (g - x) + self.D * tau * xd) / self.K
            f += (g - x0) * s[:, None]  # (N', 2)
            Phi = self._features(s)  # (N', B)
            A = Phi.T @ Phi
            lam = self.reg * np.trace(A) / self.n_basis
            weights.append(np.linalg.solve(A + lam * np.eye(self.n_basis), Phi.T @ f))
        self.weights = np.array(weights)
        self._fit_blend(shape)
        return self

    # ------------------------------------------------------------------ reproduction
    def reset(self, start: np.ndarray, target: np.ndarray) -> None:
        """Start K motions: blend the demonstrations' DMPs for each start, phase 1, at rest."""
        batch, beta = self._start_batch(start, target, self.weights is not None)  # β: (K, J)
        self._w = np.ascontiguousarray(np.einsum("kj,jbd->kdb", beta, self.weights))  # (K, 2, B)
        self._tau = beta @ self.durations  # (K,)
        self._tau_col = self._tau[:, None]  # (K, 1)
        self._x0 = batch.start.copy()  # (K, 2)
        self._s = np.ones(batch.K)
        self._v = np.zeros((batch.K, 2))
        self._batch = batch

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        """Advance phase and internal velocity to ``t`` and return ``ẋ = v / τ``, (K, 2) [mm/s]."""
        x, g, h = require_batch(self._batch, "dmp").step(x, target, t)
        tau = self._tau_col
        self._s = self._s * np.exp(-self.alpha_s * h / self._tau)
        s = self._s[:, None]
        # f(s) = s Σ ψ_i w_i / Σ ψ_i, as _features but normalized after the sum
        arg = s - self._c
        arg *= arg
        arg *= self._neg_h
        psi = exp_floored(arg)  # (K, B)
        f = np.einsum("kb,kdb->kd", psi, self._w)
        f *= s / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300)
        vdot = self.K * (g - x) - self.D * self._v - self.K * (g - self._x0) * s + self.K * f
        self._v = self._v + h * vdot / tau
        return self._v / tau


def _with_rest_tail(demo: Trajectory, tail: float) -> tuple[np.ndarray, ...]:
    """The demonstration followed by ``tail · T`` of rest at its end: ``t, x, ẋ, ẍ``, (N', ...).

    LASA demonstrations reach the target still moving (up to ~20 mm/s) and set the last velocity
    sample to 0. Fitting that last sample puts an acceleration spike into the last forcing weights;
    leaving it out learns a forcing term that keeps the motion going after ``τ``. The rest tail
    teaches the forcing term to hand over to the goal attractor instead: after ``τ`` it cancels
    ``K (g − x₀) s`` and the critically damped spring stops the motion within about a millimetre.
    """
    t = demo.t[:-1] - demo.t[0]
    x, xd = demo.pos[:-1], demo.vel[:-1]
    xdd = np.gradient(xd, t, axis=0)
    dt = float(np.median(np.diff(t)))
    n = round(tail * demo.duration / dt)
    t_rest = demo.duration + dt * np.arange(n)
    rest = np.zeros((n, 2))
    return (
        np.concatenate([t, t_rest]),
        np.concatenate([x, np.broadcast_to(demo.end, (n, 2))]),
        np.concatenate([xd, rest]),
        np.concatenate([xdd, rest]),
    )
