"""Probabilistic movement primitives reproduced by a variance-scheduled feedback law (SPEC §8).

Paraschos, Daniel, Peters, Neumann, "Probabilistic movement primitives", NIPS 2013; Paraschos,
Neumann, Peters, "A probabilistic approach to robot trajectory generation", Humanoids 2013.

Notation (positions relative to the target, ``e = x − g``, in mm; times in s)::

    z ∈ [0, z₁]  phase, z = t / τ; z₁ = 1 + tail  τ      duration of the motion
    φ(z)         B normalized Gaussian bases      w_d    weights of dimension d, (B,)
    μ_w, Σ_w     mean and covariance of w_d       Σ_y*   observation noise of the via-points
    μ(z), Σ(z)   mean and variance of e(z)        k(z)   feedback gain [1/s]

    e_d(z) = φ(z)ᵀ w_d + ε,     μ_d(z) = φ(z)ᵀ μ_w,d,     Σ(z) = Σ_d φ(z)ᵀ Σ_w,d φ(z)

Learning: per demonstration, ridge regression of its time-normalized positions ``e_j(z)``, followed
by ``tail`` of rest at the target, onto the basis gives ``w_j`` (B, 2). At ``reset`` the
demonstrations are blended with the start kernel of :mod:`armbench.methods._blend`:
``μ_w = Σ_j β_j w_j``, ``Σ_w,d = Σ_j β_j (w_j,d − μ_w,d)(…)ᵀ + σ_w² I`` (the kernel-weighted
distribution of the nearby demonstrations, with an isotropic prior ``σ_w``), ``τ = Σ_j β_j T_j``.
It is then conditioned on passing through the start at ``z = 0`` and the target at ``z = z₁``::

    μ_w ← μ_w + L (y* − Φ*ᵀ μ_w),   Σ_w ← Σ_w − L Φ*ᵀ Σ_w,   L = Σ_w Φ* (Σ_y* + Φ*ᵀ Σ_w Φ*)⁻¹

with ``Φ* = [φ(0), φ(z₁)]`` and ``y* = [x₀ − g, 0]``. The update is linear in ``y*`` with a gain
that does not depend on it, so re-conditioning on a moving target costs one multiply-add per call.

Control, with the measured ``x``::

    ẋ = μ̇(z) + k(z) (μ(z) − e),      k(z) = k₀ · clip(Σ̄ / Σ(z), 1/r, r),   z < z₁
    ẋ = −k(z₁) e,                                                         z ≥ z₁

``Σ̄`` is the mean of ``Σ(z)`` over the phase: the gain is high where the demonstrations agree
(and at the conditioned start and end) and relaxes where they vary — the idea of Paraschos et al.'s
variance-derived gains, in a first-order form that the benchmark's velocity interface can use.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from armbench.data import Shape, Trajectory
from armbench.methods._blend import BlendedMethod, require_batch
from armbench.methods._numerics import exp_floored
from armbench.methods.base import Positive, register

__all__ = ["ProMP"]

#: Phases, as fractions of z₁, at which Σ(z) is averaged into Σ̄.
_GRID = np.linspace(0.0, 1.0, 201)


@register("promp")
class ProMP(BlendedMethod):
    """Probabilistic movement primitive, blended by start, with a feedback controller.

    Args:
        n_basis: ``B``, basis functions over the phase ``[0, z₁]``. 40 resolve the LASA shapes
            to a fraction of a millimetre without fitting noise.
        basis_width: the bases' standard deviation as a multiple of their spacing.
        tail: rest appended to each demonstration, as a fraction of its duration. LASA hands
            reach the target at up to ~20 mm/s; with 0.25 the mean slows to rest before the
            phase ends (without it the velocity drops to the feedback law's in one step).
        reg: ridge factor of the weight regression, relative to the mean feature energy.
        gain: ``k₀``, the feedback gain where the variance is average [1/s]. 5 /s corrects a push
            with a time constant of 0.2 s (faster where the demonstrations agree).
        gain_ratio: ``r``, how far ``k(z)`` may move from ``k₀`` either way.
        weight_std: ``σ_w``, isotropic prior standard deviation of the weights [mm]: the
            variance the via-point conditioning may use where the demonstrations agree.
        obs_std: standard deviation of the start and target via-points [mm].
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
        "basis_width": Positive(),
        "tail": Positive(or_equal=True),
        "reg": Positive(),
        "gain": Positive(),
        "gain_ratio": Positive(minimum=1.0, or_equal=True),
        "weight_std": Positive(),
        "obs_std": Positive(),
        "blend_width": Positive(),
    }

    def __init__(
        self,
        n_basis: int = 40,
        basis_width: float = 1.0,
        tail: float = 0.25,
        reg: float = 1e-6,
        gain: float = 5.0,
        gain_ratio: float = 4.0,
        weight_std: float = 1.0,
        obs_std: float = 0.01,
        blend_width: float = 1.0,
    ) -> None:
        self._store_hyperparameters(locals())
        self._z_end = 1.0 + tail
        self._c = np.linspace(0.0, self._z_end, n_basis)  # (B,) centres
        self._sd = basis_width * self._z_end / (n_basis - 1)
        self.weights: np.ndarray | None = None
        self._init_blend()

    # ------------------------------------------------------------------ the model
    def _basis(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``φ(z)`` and ``dφ/dz`` for phases of shape (...,), each (..., B)."""
        u = (z[..., None] - self._c) / self._sd
        psi = np.exp(-0.5 * u**2)
        dpsi = -u / self._sd * psi
        S, dS = psi.sum(axis=-1, keepdims=True), dpsi.sum(axis=-1, keepdims=True)
        return psi / S, (dpsi * S - psi * dS) / S**2

    def fit(self, shape: Shape) -> ProMP:
        """Learn the weights of each demonstration of ``shape``."""
        weights = []
        for demo in shape.demos:
            z, E = self._phase_data(demo)
            Phi, _ = self._basis(z)  # (N', B)
            A = Phi.T @ Phi
            lam = self.reg * np.trace(A) / self.n_basis
            weights.append(np.linalg.solve(A + lam * np.eye(self.n_basis), Phi.T @ E))
        self.weights = np.array(weights)
        self._fit_blend(shape)
        return self

    def _phase_data(self, demo: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """Phases and target-relative positions of a demonstration and its rest tail, (N',), (N', 2).

        LASA demonstrations reach the target still moving (up to ~20 mm/s); the ``tail · T`` of
        rest at the end lets the basis bring the mean velocity smoothly to 0 before the phase
        ends, instead of the feedback law stopping the motion in one step.
        """
        z = (demo.t - demo.t[0]) / demo.duration
        dz = float(np.median(np.diff(z)))
        z_rest = np.arange(1.0 + dz, self._z_end + 0.5 * dz, dz)
        E = np.concatenate([demo.pos - demo.end, np.zeros((z_rest.size, 2))])
        return np.concatenate([z, z_rest]), E

    # ------------------------------------------------------------------ reproduction
    def reset(self, start: np.ndarray, target: np.ndarray) -> None:
        """Start K motions: blend the demonstrations for each start and condition on start, target."""
        batch, beta = self._start_batch(start, target, self.weights is not None)  # β: (K, J)
        B = self.n_basis
        mu = np.einsum("kj,jbd->kdb", beta, self.weights)  # (K, 2, B)
        dev = self.weights.transpose(2, 0, 1)[None] - mu[:, :, None]  # (K, 2, J, B)
        weighted = beta[:, None, :, None] * dev
        cov = weighted.swapaxes(-1, -2) @ dev + self.weight_std**2 * np.eye(B)  # (K, 2, B, B)

        Phi_s = self._basis(np.array([0.0, self._z_end]))[0].T  # (B, 2): φ at the via-points
        C_phi = cov @ Phi_s  # (K, 2, B, 2)
        S = Phi_s.T @ C_phi + self.obs_std**2 * np.eye(2)  # (K, 2, 2, 2)
        L = C_phi @ np.linalg.inv(S)  # (K, 2, B, 2), one column per via-point
        # μ_post = base + L[..., 0] · (x₀ − g)_d: linear in the target, kept in two parts
        base = mu - (L @ (Phi_s.T @ mu[..., None]))[..., 0]  # (K, 2, B)
        lift = L[..., 0]  # (K, 2, B)
        cov = cov - L @ C_phi.swapaxes(-1, -2)  # (K, 2, B, B)
        phi_grid, _ = self._basis(_GRID * self._z_end)  # (G, B)
        var = np.sum((phi_grid @ cov) * phi_grid, axis=(1, 3))  # (K, G)
        self._var_mean = var.mean(axis=1)  # (K,)
        self._gain_end = self._gain(var[:, -1])  # (K,)
        self._tau = beta @ self.durations  # (K,)
        self._t_end = self._z_end * self._tau  # (K,) [s]
        # what velocity contracts the bases with: the weights' two parts, and Σ(z) by anti-diagonals
        self._parts = np.ascontiguousarray(np.concatenate([base, lift], axis=1))  # (K, 4, B)
        self._var_even, self._var_odd = self._variance_terms(cov[:, 0] + cov[:, 1])
        self._batch = batch

    def _variance_terms(self, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Σ(z)`` as sums over ``2B − 1`` products of neighbouring bases, not ``B²``.

        With evenly spaced Gaussian bases, ``ψ_a ψ_b`` is ``ψ_i²`` (if ``a + b = 2i``) or
        ``ψ_i ψ_{i+1}`` (if ``a + b = 2i + 1``) times ``exp(−((a − b)² − [a − b odd]) κ)``,
        ``κ = (c₁ − c₀)² / 4 sd²``. So ``Σ(z) S(z)² = Σ_a Σ_b ψ_a ψ_b Σ_ab`` (``S = Σ_a ψ_a``) is
        ``Σ_i ψ_i² E_i + Σ_i ψ_i ψ_{i+1} O_i``, with ``E_i`` and ``O_i`` the sums of
        ``Σ_ab exp(−((a − b)² − [a − b odd]) κ)`` over ``a + b = 2i`` and ``a + b = 2i + 1``,
        computed here once per motion.

        Args:
            cov: ``Σ_w,x + Σ_w,y``, the conditioned weight covariances summed over the
                dimensions, (K, B, B).

        Returns:
            ``E`` (K, B) and ``O`` (K, B − 1).
        """
        B = self.n_basis
        i = np.arange(B)
        gap, diagonal = i[:, None] - i[None, :], (i[:, None] + i[None, :]).ravel()
        kappa = ((self._c[1] - self._c[0]) / self._sd) ** 2 / 4.0
        scaled = (cov * np.exp(-(gap**2 - gap % 2) * kappa)).reshape(len(cov), B * B)
        order = np.argsort(diagonal, kind="stable")  # entries grouped by a + b
        first = np.searchsorted(diagonal[order], np.arange(2 * B - 1))
        sums = np.add.reduceat(scaled[:, order], first, axis=1)  # (K, 2B − 1)
        return np.ascontiguousarray(sums[:, 0::2]), np.ascontiguousarray(sums[:, 1::2])

    def _gain(self, var: np.ndarray) -> np.ndarray:
        """``k(z)`` from ``Σ(z)``, (K,) -> (K,) [1/s]."""
        r = self.gain_ratio
        ratio = self._var_mean / np.maximum(var, 1e-300)
        return self.gain * np.clip(ratio, 1.0 / r, r)

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        """``μ̇(z) + k(z)(μ(z) − e)`` at ``z = t / τ``; ``−k(z₁) e`` after it, (K, 2) [mm/s]."""
        batch = require_batch(self._batch, "promp")
        x, g, _ = batch.step(x, target, t)
        e = x - g
        z = np.minimum(float(t) / self._tau, self._z_end)  # (K,)
        # _basis's quantities, normalized after the sums: φ = ψ / S, dφ/dz = (dψ − φ Σ dψ) / S,
        # dψ = −u ψ / sd
        u = (z[:, None] - self._c) / self._sd  # (K, B)
        psi = u * u
        psi *= -0.5
        psi = exp_floored(psi)
        u *= psi
        S, U = psi.sum(axis=1)[:, None], u.sum(axis=1)[:, None]  # Σ ψ, Σ u ψ: (K, 1)
        # the re-conditioned weights are w = base + lift (x₀ − g): contract both parts at once
        shift = batch.start - g
        p = np.einsum("kb,kqb->kq", psi, self._parts)  # (K, 4)
        q = np.einsum("kb,kqb->kq", u, self._parts)
        mu = (p[:, :2] + p[:, 2:] * shift) / S  # Σ φ w
        mu_dot = (mu * U - (q[:, :2] + q[:, 2:] * shift)) / (self._sd * S * self._tau[:, None])
        var = np.einsum("kb,kb->k", psi * psi, self._var_even)
        var += np.einsum("kb,kb->k", psi[:, :-1] * psi[:, 1:], self._var_odd)
        var /= (S * S)[:, 0]
        k = self._gain(var)[:, None]
        inside = (float(t) < self._t_end)[:, None]
        return np.where(inside, mu_dot + k * (mu - e), -self._gain_end[:, None] * e)
