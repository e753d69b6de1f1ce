"""CLF-DM, control-Lyapunov-function-based dynamic movements (Khansari-Zadeh & Billard, RAS 62(6), 2014).

Notation (the paper's, in target-relative coordinates so that a moving target is followed):

=============  ===================================================================================
``e``          ``x − target`` [mm]; ``ė`` its velocity [mm/s]
``f̂(e)``       the learned regression of ``ė`` on ``e``: GMR, as in the paper
``V(e)``       the control Lyapunov function, a weighted sum of asymmetric quadratic functions
``P₀, P_l``    its positive (semi-)definite matrices [1/mm²], ``l = 1 … L``; ``μ_l`` its centres [mm]
``ρ₀, κ₀``     the paper's robustness margin ``ρ(e) = ρ₀ (1 − exp(−κ₀ ‖e‖²))`` [1/s], [1/mm²]
``ε, c₀, r₀``  guaranteed convergence rates [1/s] everywhere and near the target, and the reach of
               the latter [mm] (ours, as in :mod:`armbench.methods.seds`)
=============  ===================================================================================

Energy (WSAQF)::

    V(e) = eᵀP₀e + Σ_l β_l(e) (eᵀP_l (e − μ_l))²,   β_l(e) = 1 if eᵀP_l(e − μ_l) ≥ 0 else 0,

with ``P_l = L_l L_lᵀ`` and ``P₀ = L₀L₀ᵀ + δI`` (Cholesky parameterization). ``V`` is zero only at
the target, radially unbounded, and ``eᵀ∇V(e) ≥ 2V(e) > 0`` for ``e ≠ 0``. It is learned by
minimizing the paper's smooth penalty on ``ψ_n = ∇V(e_n)ᵀė_n / (‖∇V(e_n)‖ ‖ė_n‖)`` along the
demonstrations, ``J = mean_n [(1 + w̄)/2 sign(ψ_n) ψ_n² + (1 − w̄)/2 ψ_n²]`` (``w̄ = 10⁻⁴``: a
violation ``ψ > 0`` costs ``ψ²``, compliance earns a little), with L-BFGS-B and the analytic
gradient, positions scaled by their RMS distance to the target, Cholesky entries in ``[−1, 1]``
and centres within 1.5 RMS distances (bounds that keep ``V`` from growing steep where there are no
data); then ``V`` is scaled so that its mean over the demonstrations' starts is 1.

Runtime correction (the paper's eq. 19, in closed form): with ``u = f̂(e)``, if
``∇V(e)ᵀu > −ρ(e)`` then ``u ← u − ((∇V(e)ᵀu + ρ(e)) / ‖∇V(e)‖²) ∇V(e)``. Afterwards
``V̇ = ∇Vᵀu ≤ −ρ(e) < 0`` away from the target: the target is globally asymptotically stable.

Our choices, for the benchmark's end rule (within 1 mm, slower than 1 mm/s, in 3 × the reference
demonstration's duration, SPEC §4.3):

- The margin is ``ρ(e) = max(ρ₀ (1 − exp(−κ₀‖e‖²)), (ε + c₀ exp(−‖e‖²/2r₀²)) eᵀ∇V(e))``. The
  paper's term alone bounds ``V̇`` by a constant far from the target, which is slow wherever ``V``
  is large; since ``eᵀ∇V ≥ 2V`` the second term makes ``V`` decay at least as ``exp(−2εt)``
  everywhere and as ``exp(−2(ε + exp(−½)c₀)t)`` within ``r₀`` — SEDS's guarantee with ``V = eᵀe``.
  It moves the correction at most ``(ε + c₀)‖e‖`` along ``−∇V``, so explicit Euler at the
  demonstrations' sample period stays stable. ``c₀`` defaults to
  :func:`armbench.methods.gmm.near_target_rate`.
- GMR's velocity at the target, ``f̂₀ = GMR(0)``, is generally not zero, and after the correction
  its part along the level set of ``V`` would circle the target faster than the end rule's 1 mm/s.
  It is removed near the target: ``f̂(e) = GMR(e) − f̂₀ exp(−‖e‖²/2r₀²)``, so ``f̂(0) = 0``.
- GMR is fitted as in :mod:`armbench.methods.gmr`, with the target as a rest point.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from scipy.optimize import minimize

from armbench.data import Shape
from armbench.methods._numerics import ordered_sum
from armbench.methods.base import Positive, register
from armbench.methods.gmm import (
    MIXTURE_BOUNDS,
    STABLE_BOUNDS,
    MixtureVelocity,
    kmeans_pp,
    near_target_pull,
)

#: ``w̄``, the paper's small reward for compliant samples in the energy's cost.
W_BAR = 1e-4
#: ``δ``: ``P₀ = L₀L₀ᵀ + δI`` during learning (positions scaled by their RMS distance to the target,
#: Cholesky entries in [−1, 1]): keeps ``P₀`` well conditioned (≤ 21).
P0_FLOOR = 0.1
#: The centres ``μ_l`` stay within this many RMS distances of the target.
MU_BOUND = 1.5


@register("clfdm")
class CLFDM(MixtureVelocity):
    """GMR corrected online by a learned control Lyapunov function (WSAQF).

    Args:
        n_components: ``K``, GMR's number of Gaussians.
        n_asym: ``L``, the number of asymmetric terms of the energy.
        reg: EM's covariance regularization (in units of each dimension's data variance).
        seed: seeds EM's k-means++ initialization and the energy's initial centres.
        subsample: learn from every this many samples of each demonstration.
        rest_weight: GMR's extra rest samples at the target, as a fraction of the data (see
            :func:`armbench.methods.gmm.fit_velocity_gmm`).
        rho0: ``ρ₀`` [1/s, in units of the normalized energy, which is 1 at the starts]; ``None``
            is ``0.1 / τ`` (``τ`` the mean demonstration duration [s]).
        kappa0: ``κ₀`` [1/mm²]; ``None`` is one over the mean squared distance of the
            demonstrations from the target.
        min_rate: ``ε``, the rate at which ``V`` decays at least as ``exp(−2εt)`` everywhere [1/s].
        target_rate: ``c₀``, the extra rate near the target [1/s]; ``None`` sets it from the shape.
        target_radius: ``r₀`` [mm]; ``None`` is 10 % of the span.
        max_iter: at most this many L-BFGS-B iterations for the energy.

    Attributes:
        priors, means, covs: GMR's mixture over ``[e [mm]; ė [mm/s]]``, (K,), (K, 4), (K, 4, 4).
        bias: ``f̂₀``, GMR's velocity at the target, shape (2,) [mm/s].
        P0: ``P₀``, shape (2, 2) [1/mm²].
        P: ``P_l``, shape (L, 2, 2) [1/mm²].
        mu: ``μ_l``, shape (L, 2) [mm].
        rho0_, kappa0_, target_rate_, target_radius_: the ``ρ₀`` [1/s], ``κ₀`` [1/mm²], ``c₀``
            [1/s] and ``r₀`` [mm] in use.
    """

    state_keys = (
        "priors",
        "means",
        "covs",
        "bias",
        "P0",
        "P",
        "mu",
        "rho0_",
        "kappa0_",
        "target_rate_",
        "target_radius_",
    )
    bounds: ClassVar[dict[str, Positive]] = {
        **MIXTURE_BOUNDS,
        **STABLE_BOUNDS,
        "n_asym": Positive(or_equal=True, store=int),
        "rho0": Positive(store=float),
        "kappa0": Positive(store=float),
    }

    def __init__(
        self,
        n_components: int = 7,
        n_asym: int = 3,
        reg: float = 1e-3,
        seed: int = 0,
        subsample: int = 5,
        rest_weight: float = 0.03,
        rho0: float | None = None,
        kappa0: float | None = None,
        min_rate: float = 0.3,
        target_rate: float | None = None,
        target_radius: float | None = None,
        max_iter: int = 500,
    ) -> None:
        self._store_hyperparameters(locals())
        self._init_mixture()
        self.bias = None
        self.P0 = self.P = self.mu = None
        self.rho0_ = self.kappa0_ = self.target_rate_ = self.target_radius_ = float("nan")
        self._energy: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # _energy_columns

    # ------------------------------------------------------------------ learning
    def fit(self, shape: Shape) -> CLFDM:
        e, v, rng = self._fit_mixture(shape)
        self.bias = self._gmr()(np.zeros((1, 2)))[0]
        self.P0, self.P, self.mu = learn_energy(e, v, self.n_asym, rng, self.max_iter)
        starts = np.array([d.start - shape.target for d in shape.demos])
        norm = float(np.mean(energy(starts, self.P0, self.P, self.mu)))
        self.P0, self.P = self.P0 / norm, self.P / np.sqrt(norm)
        self._energy = None
        self.target_rate_, self.target_radius_ = near_target_pull(shape, self.target_rate, self.target_radius)
        self.rho0_ = float(self.rho0 if self.rho0 is not None else 0.1 / shape.mean_duration)
        scale = float(np.sqrt(np.mean(np.sum(e * e, axis=1))))
        self.kappa0_ = float(self.kappa0 if self.kappa0 is not None else 1.0 / scale**2)
        return self

    # ------------------------------------------------------------------ reproduction
    def margin(self, e: np.ndarray, grad: np.ndarray | None = None) -> np.ndarray:
        """``ρ(e)``, the decrease of ``V`` the correction enforces, for points e (N, 2); (N,).

        Args:
            e: positions relative to the target [mm].
            grad: ``∇V(e)`` if already computed, (N, 2).
        """
        g = energy_gradient(e, self.P0, self.P, self.mu) if grad is None else grad
        r2 = np.sum(e * e, axis=1)
        paper = self.rho0_ * (1.0 - np.exp(-self.kappa0_ * r2))
        rate = self.min_rate + self.target_rate_ * np.exp(-0.5 * r2 / self.target_radius_**2)
        return np.maximum(paper, rate * np.sum(e * g, axis=1))

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        gmr = self._gmr()
        if self._energy is None:
            self._energy = _energy_columns(self.P0, self.P, self.mu)
        e = np.asarray(x, dtype=float) - target
        et = e.T
        r2 = et[0] * et[0] + et[1] * et[1]  # (N,)
        near = np.exp(-0.5 * r2 / self.target_radius_**2)
        u = gmr(e) - near[:, None] * self.bias
        g = _gradient(et, *self._energy).T  # (N, 2)
        # the margin ρ(e), as in margin(), sharing the near-target factor
        paper = self.rho0_ * (1.0 - np.exp(-self.kappa0_ * r2))
        rate = self.min_rate + self.target_rate_ * near
        rho = np.maximum(paper, rate * (e[:, 0] * g[:, 0] + e[:, 1] * g[:, 1]))
        excess = g[:, 0] * u[:, 0] + g[:, 1] * u[:, 1] + rho  # V̇ + ρ before the correction
        g2 = g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1]
        fix = (excess > 0) & (g2 > 0)
        step = np.where(fix, excess / np.where(g2 > 0, g2, 1.0), 0.0)
        return u - step[:, None] * g


# --------------------------------------------------------------------------- the energy
def energy(e: np.ndarray, P0: np.ndarray, P: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``V(e)``, the WSAQF, for points e (N, 2); returns (N,)."""
    quad = np.sum(e * np.sum(P0[None] * e[:, None, :], axis=-1), axis=1)
    s = _asym(e, P, mu)  # (N, L)
    return quad + np.sum(np.maximum(s, 0.0) ** 2, axis=1)


def energy_gradient(e: np.ndarray, P0: np.ndarray, P: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``∇V(e)`` for points e (N, 2); returns (N, 2).

    ``∇V = 2P₀e + Σ_l 2 max(s_l, 0) P_l (2e − μ_l)`` with ``s_l = eᵀP_l(e − μ_l)``.
    """
    return _gradient(np.asarray(e, dtype=float).T, *_energy_columns(P0, P, mu)).T


def _energy_columns(
    P0: np.ndarray, P: np.ndarray, mu: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P₀`` (2, 2), ``P_l`` as (2, 2, L, 1) and ``μ_l`` as (2, L, 1), the layout of :func:`_gradient`."""
    P = np.asarray(P, dtype=float)
    mu = np.asarray(mu, dtype=float)
    return np.asarray(P0, dtype=float), P.transpose(1, 2, 0)[..., None].copy(), mu.T[:, :, None].copy()


def _gradient(et: np.ndarray, P0: np.ndarray, Pc: np.ndarray, muc: np.ndarray) -> np.ndarray:
    """``∇V`` at points et (2, N), shape (2, N); the parameters from :func:`_energy_columns`.

    Elementwise over the points, the terms ``l`` added in order (see :func:`ordered_sum`).
    """
    g = 2.0 * (P0[:, :1] * et[0] + P0[:, 1:] * et[1])  # 2P₀e
    if Pc.shape[2] == 0:
        return g
    e = et[:, None, :]  # (2, 1, N)
    s = ordered_sum(e * ordered_sum(Pc * (e - muc)[None], axis=1), axis=0)  # (L, N): eᵀP_l(e − μ_l)
    Pw = ordered_sum(Pc * (2.0 * e - muc)[None], axis=1)  # (2, L, N): P_l (2e − μ_l)
    return g + 2.0 * ordered_sum(np.maximum(s, 0.0) * Pw, axis=1)


def _asym(e: np.ndarray, P: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``s_l = eᵀP_l(e − μ_l)``, shape (N, L)."""
    d = e[:, None, :] - mu[None]  # (N, L, 2)
    Pd = np.sum(P[None] * d[:, :, None, :], axis=-1)  # (N, L, 2)
    return np.sum(e[:, None, :] * Pd, axis=-1)


def learn_energy(
    e: np.ndarray, v: np.ndarray, n_asym: int, rng: np.random.Generator, max_iter: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit the WSAQF to demonstrations by the paper's penalty (see the module docstring).

    Args:
        e: positions relative to the target (N, 2) [mm].
        v: velocities (N, 2) [mm/s].
        n_asym: ``L``.
        rng: draws the initial centres ``μ_l`` (k-means++ over the positions).
        max_iter: at most this many L-BFGS-B iterations.

    Returns:
        ``P₀`` (2, 2), ``P_l`` (L, 2, 2) [1/mm²] and ``μ_l`` (L, 2) [mm] (unnormalized scale).
    """
    speed = np.linalg.norm(v, axis=1)
    dist = np.linalg.norm(e, axis=1)
    scale = float(np.sqrt(np.mean(dist**2)))
    keep = (speed > 1e-3 * speed.max()) & (dist > 1e-3 * scale)
    es, vhat = e[keep] / scale, v[keep] / speed[keep, None]
    mu0 = kmeans_pp(es, n_asym, rng) if n_asym else np.zeros((0, 2))
    theta0 = np.concatenate(
        [[1.0, 0.0, 1.0], np.tile([0.5, 0.0, 0.5], n_asym), np.clip(mu0, -MU_BOUND, MU_BOUND).ravel()]
    )
    bounds = (
        [(0.0, 1.0), (-1.0, 1.0), (0.0, 1.0)] * (1 + n_asym)  # L₀, L_l
        + [(-MU_BOUND, MU_BOUND)] * (2 * n_asym)  # μ_l
    )
    res = minimize(
        _energy_cost,
        theta0,
        args=(es, vhat, n_asym),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": max_iter},
    )
    theta = res.x if np.all(np.isfinite(res.x)) else theta0
    P0, P, mu = _energy_params(theta, n_asym)
    return P0 / scale**2, P / scale**2, mu * scale


def _lower(q: np.ndarray) -> np.ndarray:
    """Lower-triangular 2×2 matrices from (…, 3) entries (l00, l10, l11)."""
    L = np.zeros((*q.shape[:-1], 2, 2))
    L[..., 0, 0], L[..., 1, 0], L[..., 1, 1] = q[..., 0], q[..., 1], q[..., 2]
    return L


def _energy_params(theta: np.ndarray, n_asym: int):
    L0 = _lower(theta[:3])
    Ls = _lower(theta[3 : 3 + 3 * n_asym].reshape(n_asym, 3))
    mu = theta[3 + 3 * n_asym :].reshape(n_asym, 2)
    P0 = L0 @ L0.T + P0_FLOOR * np.eye(2)
    return P0, Ls @ np.swapaxes(Ls, 1, 2), mu


def _energy_cost(theta: np.ndarray, e: np.ndarray, vhat: np.ndarray, n_asym: int):
    """The paper's penalty on ``ψ`` and its gradient with respect to θ."""
    n = e.shape[0]
    L0 = _lower(theta[:3])
    Ls = _lower(theta[3 : 3 + 3 * n_asym].reshape(n_asym, 3))
    mu = theta[3 + 3 * n_asym :].reshape(n_asym, 2)
    P0 = L0 @ L0.T + P0_FLOOR * np.eye(2)
    P = Ls @ np.swapaxes(Ls, 1, 2)
    d = e[:, None, :] - mu[None]  # (N, L, 2)
    w = 2.0 * e[:, None, :] - mu[None]  # (N, L, 2)
    Pd = np.sum(P[None] * d[:, :, None, :], axis=-1)
    Pw = np.sum(P[None] * w[:, :, None, :], axis=-1)
    s = np.sum(e[:, None, :] * Pd, axis=-1)  # (N, L)
    on = s > 0
    m = np.where(on, s, 0.0)
    g = 2.0 * (e @ P0.T) + 2.0 * np.sum(m[:, :, None] * Pw, axis=1)  # ∇V, (N, 2)
    gn = np.sqrt(np.sum(g * g, axis=1))
    gn = np.maximum(gn, 1e-12)
    psi = np.sum(g * vhat, axis=1) / gn
    cost = float(np.mean(0.5 * (1 + W_BAR) * np.sign(psi) * psi**2 + 0.5 * (1 - W_BAR) * psi**2))
    dpsi = ((1 + W_BAR) * np.abs(psi) + (1 - W_BAR) * psi) / n
    a = dpsi[:, None] * (vhat / gn[:, None] - psi[:, None] * g / gn[:, None] ** 2)  # dJ/d∇V
    G0 = 2.0 * a.T @ e  # dJ/dP₀
    aPw = np.sum(a[:, None, :] * Pw, axis=-1)  # (N, L)
    coef = 2.0 * np.where(on, aPw, 0.0)  # (N, L)
    Pe = np.sum(P[None] * e[:, None, None, :], axis=-1)  # (N, L, 2)
    Pa = np.sum(P[None] * a[:, None, None, :], axis=-1)  # (N, L, 2)
    GP = np.einsum("nl,ni,nlj->lij", coef, e, d) + 2.0 * np.einsum("nl,ni,nlj->lij", m, a, w)
    gmu = -np.sum(coef[:, :, None] * Pe + 2.0 * m[:, :, None] * Pa, axis=0)  # (L, 2)
    gL0 = (G0 + G0.T) @ L0
    gLs = (GP + np.swapaxes(GP, 1, 2)) @ Ls
    grad = np.concatenate(
        [
            [gL0[0, 0], gL0[1, 0], gL0[1, 1]],
            np.stack([gLs[:, 0, 0], gLs[:, 1, 0], gLs[:, 1, 1]], axis=1).ravel(),
            gmu.ravel(),
        ]
    )
    return cost, grad
