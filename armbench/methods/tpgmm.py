"""Task-parameterized Gaussian mixture model with start and target frames (SPEC §8).

Calinon, Alizadeh, Caldwell, "On improving the extrapolation capability of task-parameterized
movement models", IROS 2013; Calinon, "A tutorial on task-parameterized movement learning and
retrieval", Intelligent Service Robotics 9(1), 2016.

Notation (positions in mm, phase dimensionless, times in s)::

    ξ = [z, x, x']  a sample: phase z = t / T, position x and phase velocity x' = T ẋ, (5,)
    p ∈ {0, 1}      the frames: 0 = start (origin x₀), 1 = target (origin g)
    A_p, b_p        a frame's orientation and origin: A = diag(1, R, R) with R's first axis
                    along x₀ → g; b_p = [0, origin, 0]
    π_c             prior of component c, c = 1 … C
    μ_c⁽ᵖ⁾, Σ_c⁽ᵖ⁾   component c seen from frame p, (5,), (5, 5)
    x̂(z), x̂̇(z)     the retrieved reference position and velocity
    K_p, K_v        stiffness [1/s²] and damping [1/s] of the virtual spring–damper
    v               internal velocity [mm/s]

Learning: every demonstration's samples are expressed in both of its frames,
``ξ⁽ᵖ⁾ = A_p⁻¹ (ξ − b_p)``, and one EM fits ``π_c, μ_c⁽ᵖ⁾, Σ_c⁽ᵖ⁾`` to both views at once
(the likelihood of a sample under component c is the product over frames). EM starts from C equal
slices of the phase, so fitting is deterministic. One TP-GMM per start region
(:func:`armbench.methods._blend.start_regions`): a single demonstration cannot tell the frames
apart — both see the same variance — so the per-demonstration models of DMP and ProMP become
per-region models here; they are blended at ``reset`` by the summed start-kernel weights of their
demonstrations.

Retrieval for a new start and target, at phase ``z = t / τ``: Gaussian mixture regression on the
phase in each frame gives ``N(m⁽ᵖ⁾(z), S⁽ᵖ⁾(z))`` over ``[x, x']``; mapped to the world
(``A_p m + b_p``, ``A_p S A_pᵀ``) the frames are combined by the product of Gaussians::

    Ŝ = (Σ_p (A_p S⁽ᵖ⁾ A_pᵀ)⁻¹)⁻¹,   [x̂, x̂'] = Ŝ Σ_p (A_p S⁽ᵖ⁾ A_pᵀ)⁻¹ (A_p m⁽ᵖ⁾ + b_p),
    x̂̇ = x̂' / τ

This is the "GMR in each frame, then product" order of Calinon's TP-GMR; the other order (product of
the joint Gaussians, then GMR) sharpens the phase marginals and, with phase as the only input,
made the reference speed oscillate by ±50 % between components on LASA. Encoding the velocity
(Calinon's ``[x, ẋ]`` models) keeps the reference velocity smooth, which is what the spring–damper
follows. The target frame's origin is the current target at every call, so the target frame
follows a moving target; the frames' orientation is fixed at ``reset``.

Reproduction, with the measured ``x``::

    v̇ = K_p (x̂ − x) + K_v (x̂̇ − v),   ẋ = v          (x̂ = g, x̂̇ = 0 once t ≥ τ)

``v`` is integrated by a semi-implicit Euler step over the time since the previous call.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from armbench.data import Shape, Trajectory
from armbench.errors import MethodError
from armbench.methods._blend import BlendedMethod, require_batch
from armbench.methods._numerics import exp_floored
from armbench.methods.base import Positive, register

__all__ = ["TPGMM"]

#: Variance floor of the phase dimension (phase is in [0, 1]).
_REG_PHASE = 1e-5


def _rotation(direction: np.ndarray) -> np.ndarray:
    """Rotations whose first axis is along ``direction``, (..., 2) -> (..., 2, 2).

    A zero direction (start on the target) gives the identity.
    """
    n = np.linalg.norm(direction, axis=-1, keepdims=True)
    u = np.where(n > 1e-9, direction / np.maximum(n, 1e-300), np.array([1.0, 0.0]))
    R = np.empty((*u.shape[:-1], 2, 2))
    R[..., 0, 0], R[..., 1, 0] = u[..., 0], u[..., 1]
    R[..., 0, 1], R[..., 1, 1] = -u[..., 1], u[..., 0]
    return R


def _log_gauss(X: np.ndarray, mu: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Log densities of samples under Gaussians.

    Args:
        X: samples, (P, N, n).
        mu: means, (C, P, n).
        cov: covariances, (C, P, n, n).

    Returns:
        (N, C, P).
    """
    L = np.linalg.cholesky(cov)  # (C, P, n, n)
    diff = X[None] - mu[:, :, None, :]  # (C, P, N, n)
    Linv = np.linalg.inv(L)  # (C, P, n, n)
    sol = diff @ Linv.swapaxes(-1, -2)  # rows of L⁻¹ (ξ − μ), (C, P, N, n)
    logdet = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(axis=-1)  # (C, P)
    n = X.shape[-1]
    ll = -0.5 * (np.sum(sol**2, axis=-1) + logdet[..., None] + n * math.log(2 * math.pi))
    return ll.transpose(2, 0, 1)


#: The upper-triangle entries ``(i, j)``, ``i ≤ j``, of a symmetric 4 × 4 matrix, as packed here.
_PAIRS = [(i, j) for i in range(4) for j in range(i, 4)]
#: ``_PACKED[i, j]``: where entry ``(i, j)`` of a symmetric 4 × 4 matrix is in its packed form.
_PACKED = np.array([[_PAIRS.index((min(i, j), max(i, j))) for j in range(4)] for i in range(4)])


def _solve_spd(M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve ``M y = rhs`` for symmetric positive definite 4 × 4 ``M``, elementwise over a batch.

    Gaussian elimination without pivoting on the upper triangle (stable for such ``M``, as
    Cholesky is).

    Args:
        M: the matrices packed as in :data:`_PAIRS`, (R, 10, K).
        rhs: (R, 4, K).

    Returns:
        ``y``, (R, 4, K).
    """
    n = rhs.shape[1]
    U = {pair: M[:, q] for q, pair in enumerate(_PAIRS)}  # each (R, K)
    y = [rhs[:, i] for i in range(n)]
    for j in range(n - 1):  # to upper triangular; the multipliers M_ij / M_jj with M_ij = M_ji
        for i in range(j + 1, n):
            f = U[j, i] / U[j, j]
            for k in range(i, n):
                U[i, k] = U[i, k] - f * U[j, k]
            y[i] = y[i] - f * y[j]
    for i in range(n - 1, -1, -1):  # back substitution
        for k in range(i + 1, n):
            y[i] = y[i] - U[i, k] * y[k]
        y[i] = y[i] / U[i, i]
    return np.stack(y, axis=1)


def fit_tpgmm(
    X: np.ndarray, n_components: int, reg: np.ndarray, n_iter: int, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """EM for a task-parameterized GMM (Calinon 2016, eqs. 5–8).

    Args:
        X: the samples seen from each frame, (P, N, n); column 0 is the phase.
        n_components: ``C``.
        reg: variance floor added to every covariance's diagonal, (n,).
        n_iter: at most this many EM iterations.
        tol: stop when the mean log-likelihood per sample improves by less than this.

    Returns:
        ``priors`` (C,), ``means`` (C, P, n), ``covs`` (C, P, n, n).
    """
    N = X.shape[1]
    C = n_components
    # initialization: C equal slices of the phase (deterministic)
    slot = np.minimum((X[0, :, 0] * C).astype(int), C - 1)
    gamma = np.zeros((N, C))
    gamma[np.arange(N), slot] = 1.0
    gamma += 1e-6  # no empty component
    prev = -np.inf
    for _ in range(n_iter):
        # M-step
        Nc = gamma.sum(axis=0)  # (C,)
        priors = Nc / Nc.sum()
        means = (gamma.T @ X).transpose(1, 0, 2) / Nc[:, None, None]  # (C, P, n)
        diff = X[None] - means[:, :, None, :]  # (C, P, N, n)
        weighted = diff * gamma.T[:, None, :, None]
        covs = weighted.swapaxes(-1, -2) @ diff / Nc[:, None, None, None]  # (C, P, n, n)
        covs = covs + np.diag(reg)
        # E-step
        ll = _log_gauss(X, means, covs).sum(axis=2) + np.log(priors)  # (N, C)
        top = ll.max(axis=1, keepdims=True)
        lse = top[:, 0] + np.log(np.exp(ll - top).sum(axis=1))
        gamma = np.exp(ll - lse[:, None])
        score = float(lse.mean())
        if score - prev < tol:
            break
        prev = score
    return priors, means, covs


@register("tpgmm")
class TPGMM(BlendedMethod):
    """TP-GMM with start and target frames, reproduced through a virtual spring–damper.

    Args:
        n_components: ``C``, Gaussians per model. GMR on the phase needs a few per bend; 16
            follow the most curved LASA shapes (12 lose about 5 % of speed-profile R², 8 more).
        reg: variance floor of the positions [mm²] (the phase velocities get
            ``reg · (T̄ v̄ / l)²``: the same floor relative to their typical size). It sets how
            strongly a frame in which the demonstrations agree (the start frame near the start)
            dominates the other.
        stiffness: ``K_p`` [1/s²]. The reference velocity carries the motion, the spring only
            corrects drift and pushes: 100 (ω = 10 rad/s) returns from a push in about 0.5 s.
        damping: ``K_v`` [1/s]; ``None`` for critical damping ``2√K_p``.
        n_iter: at most this many EM iterations.
        tol: EM stops when the mean log-likelihood per sample improves by less than this.
        n_samples: samples per demonstration used for EM (evenly spaced in time).
        blend_width: the start kernel's width as a multiple of the start spread ``σ``.

    Attributes (fitted):
        priors: ``π_c`` of each region's model, (R, C).
        means: ``μ_c⁽ᵖ⁾``, (R, C, 2, 5).
        covs: ``Σ_c⁽ᵖ⁾``, (R, C, 2, 5, 5).
        regions: the start region of each demonstration, (J,).
        durations: ``T_j``, (J,) [s].
        starts: demonstration starts relative to their ends, (J, 2) [mm].
        width: the kernel width ``σ`` [mm].
    """

    state_keys = ("priors", "means", "covs", "regions", "durations", "starts", "width")
    bounds: ClassVar[dict[str, Positive]] = {
        "n_components": Positive(integer=True),
        "reg": Positive(),
        "stiffness": Positive(),
        "damping": Positive(),
        "n_iter": Positive(integer=True),
        "tol": Positive(),
        "n_samples": Positive(minimum=1, integer=True),
        "blend_width": Positive(),
    }

    def __init__(
        self,
        n_components: int = 16,
        reg: float = 0.01,
        stiffness: float = 100.0,
        damping: float | None = None,
        n_iter: int = 50,
        tol: float = 1e-6,
        n_samples: int = 200,
        blend_width: float = 1.0,
    ) -> None:
        self._store_hyperparameters(locals())
        self.Kp = float(stiffness)
        self.Kv = 2.0 * math.sqrt(self.Kp) if damping is None else float(damping)
        self.priors: np.ndarray | None = None
        self.means: np.ndarray | None = None
        self.covs: np.ndarray | None = None
        self.regions: np.ndarray | None = None
        self._init_blend()

    # ------------------------------------------------------------------ learning
    def fit(self, shape: Shape) -> TPGMM:
        """One TP-GMM per start region of ``shape``'s demonstrations."""
        self.regions = self._fit_blend(shape)
        reg_v = self.reg * (self.durations.mean() * shape.mean_speed / shape.span) ** 2
        reg = np.array([_REG_PHASE, self.reg, self.reg, reg_v, reg_v])
        models = []
        for r in range(int(self.regions.max()) + 1):
            views = [self._frame_views(shape.demos[j]) for j in np.flatnonzero(self.regions == r)]
            X = np.concatenate(views, axis=1)  # (2, N, 5)
            models.append(fit_tpgmm(X, self.n_components, reg, self.n_iter, self.tol))
        self.priors = np.array([m[0] for m in models])
        self.means = np.array([m[1] for m in models])
        self.covs = np.array([m[2] for m in models])
        return self

    def _frame_views(self, demo: Trajectory) -> np.ndarray:
        """A demonstration's samples ``[z, x, x']`` seen from its start and target frames.

        Returns:
            (2, n, 5). LASA sets the last velocity sample to 0 however fast the hand arrives;
            that sample is left out.
        """
        idx = np.unique(np.linspace(0, len(demo) - 2, self.n_samples).round().astype(int))
        z = (demo.t[idx] - demo.t[0]) / demo.duration
        R = _rotation(demo.end - demo.start)  # (2, 2)
        vel = demo.vel[idx] * demo.duration @ R  # R⁻¹ x' for each row
        views = []
        for origin in (demo.start, demo.end):
            local = (demo.pos[idx] - origin) @ R  # R⁻¹ (x − b) for each row
            views.append(np.column_stack([z, local, vel]))
        return np.array(views)

    # ------------------------------------------------------------------ retrieval
    def reset(self, start: np.ndarray, target: np.ndarray) -> None:
        """Start K motions: place the frames and condition every component on the phase."""
        batch, beta = self._start_batch(start, target, self.priors is not None)  # β: (K, J)
        n_regions = self.priors.shape[0]
        self._rho = np.stack(
            [beta[:, self.regions == r].sum(axis=1) for r in range(n_regions)], axis=1
        )  # (K, R)
        self._tau = beta @ self.durations  # (K,)
        # the phase marginal is the same in both frames (A leaves z alone)
        mu, cov = self.means, self.covs  # (R, C, P, 5), (R, C, P, 5, 5)
        self._mz = mu[:, :, 0, 0]  # (R, C)
        self._vz = cov[:, :, 0, 0, 0]  # (R, C)
        self._logc = np.log(self.priors) - 0.5 * np.log(2 * math.pi * self._vz)
        # conditionals on z in each frame's own coordinates: m = μ_o + a (z − μ_z), S
        a = cov[..., 1:, 0] / cov[..., 0, 0][..., None]  # (R, C, P, 4)
        S = cov[..., 1:, 1:] - a[..., :, None] * cov[..., 0, 1:][..., None, :]  # (R, C, P, 4, 4)
        icpt = mu[..., 1:] - a * mu[..., :1]  # m = icpt + a z
        # Both frames share the orientation A = diag(R, R) on [x, x'] (R along x₀ → g), so the
        # product of their Gaussians is taken in that orientation and rotated to the world once
        # (see reference). Per call, every component's terms are mixed by one product with the
        # responsibilities: m = icpt + a z of both frames, S⁽⁰⁾ and S⁽⁰⁾ + S⁽¹⁾ (packed, _PAIRS).
        C = self.priors.shape[1]
        upper = tuple(np.array(_PAIRS).T)
        terms = np.concatenate(
            [
                icpt.reshape(n_regions, C, 8),
                a.reshape(n_regions, C, 8),
                S[:, :, 0][..., upper[0], upper[1]],
                (S[:, :, 0] + S[:, :, 1])[..., upper[0], upper[1]],
            ],
            axis=2,
        )  # (R, C, 36)
        self._terms = terms.transpose(0, 2, 1).copy()  # (R, 36, C)
        self._rot = _rotation(target - batch.start)  # (K, 2, 2)
        self._start_local = np.einsum("kji,kj->ik", self._rot, batch.start)  # Rᵀ x₀, (2, K)
        self._v = np.zeros((batch.K, 2))
        self._batch = batch

    def reference(self, target: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``x̂`` and ``x̂̇`` at phase ``t / τ`` for the current targets, each (K, 2) [mm], [mm/s].

        The regression itself; :meth:`velocity` holds the target once the phase has ended.

        Computed in the frames' common orientation ``A``: with ``n⁽ᵖ⁾ = m⁽ᵖ⁾ + Aᵀ b_p`` the product
        of the two frames' Gaussians has the mean ``n⁽⁰⁾ + S⁽⁰⁾ (S⁽⁰⁾ + S⁽¹⁾)⁻¹ (n⁽¹⁾ − n⁽⁰⁾)``,
        the module docstring's ``Ŝ Σ_p …`` with one 4 × 4 solve in place of three inverses; the
        regions' means are blended, then rotated to the world by ``A``.
        """
        batch = require_batch(self._batch, "tpgmm")
        target = np.asarray(target, dtype=float)
        if target.shape != (batch.K, 2):
            raise MethodError(f"tpgmm.reference needs target ({batch.K}, 2), got {target.shape}")
        z = float(t) / self._tau  # (K,)
        dz = z - self._mz[:, :, None]  # (R, C, K)
        logh = self._logc[:, :, None] - 0.5 * dz**2 / self._vz[:, :, None]
        logh -= logh.max(axis=1, keepdims=True)
        h = exp_floored(logh)
        h /= h.sum(axis=1, keepdims=True)  # (R, C, K) responsibilities, per region
        mix = self._terms @ h  # (R, 36, K)
        n = mix[:, :8] + mix[:, 8:16] * z  # [n⁽⁰⁾; n⁽¹⁾] before the origins, (R, 8, K)
        n[:, :2] += self._start_local
        R = self._rot
        n[:, 4:6] += R[:, 0].T * target[:, 0] + R[:, 1].T * target[:, 1]  # Rᵀ g, (2, K)
        y = _solve_spd(mix[:, 26:36], n[:, 4:] - n[:, :4])
        S0 = mix[:, 16 + _PACKED]  # (R, 4, 4, K)
        m_hat = n[:, :4] + np.einsum("rijk,rjk->rik", S0, y)  # (R, 4, K)
        m = np.einsum("kr,rik->ik", self._rho, m_hat)  # (4, K), in the frames' orientation
        x_hat = R[:, :, 0] * m[0][:, None] + R[:, :, 1] * m[1][:, None]  # (K, 2): R m
        x_dot = R[:, :, 0] * m[2][:, None] + R[:, :, 1] * m[3][:, None]
        return x_hat, x_dot / self._tau[:, None]

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        """One spring–damper step toward the reference; returns ``v``, (K, 2) [mm/s]."""
        x, g, h = require_batch(self._batch, "tpgmm").step(x, target, t)
        x_hat, x_dot = self.reference(g, t)
        inside = (float(t) < self._tau)[:, None]
        x_hat = np.where(inside, x_hat, g)
        x_dot = np.where(inside, x_dot, 0.0)
        a = self.Kp * (x_hat - x) + self.Kv * (x_dot - self._v)
        self._v = self._v + h * a
        return self._v
