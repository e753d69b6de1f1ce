"""Neurally imprinted vector fields (NiVF) — a Lyapunov-constrained extreme learning machine.

Lemme, Neumann, Reinhart, Steil, "Neural learning of vector fields for encoding stable dynamical
systems", Neurocomputing 141, 2014; Neumann, Lemme, Steil, "Neural learning of stable dynamical
systems based on data-driven Lyapunov candidates", IROS 2013 (SPEC §8, METHODS.md "NiVF").

Notation (target-relative coordinates, so a moving target is followed without refitting):

=========  ==================================================================================
``e``      ``x − target`` [mm]
``s``      the input scale: the largest distance of any demonstration sample from the target [mm]
``u``      ``e / s``, the normalized state (the demonstrations lie in the unit disc)
``h(u)``   ``tanh(W_in u + b)``, the ``R`` hidden units; ``W_in`` (R, 2) and ``b`` (R,) fixed
``f(u)``   ``W_out h(u)``, the normalized velocity ``u̇`` [1/s]; ``W_out`` (2, R) is learned
``ė``      ``s · f(e / s)`` [mm/s], the velocity the method returns
``V``      ``uᵀPu``, the Lyapunov candidate: ``P = I`` (Lemme 2014, the default) or fitted
``δ, δ₀``  guaranteed convergence rates [1/s], away from and near the target
``ρ``      the radius (in units of ``s``) of the neighbourhood of the target where ``δ₀`` applies
=========  ==================================================================================

Learning is one quadratic program in the ``2R`` entries of ``W_out``: ridge regression of the
demonstrations' normalized velocities on their hidden states, subject to

* ``W_out h(0) = 0``: the target is a fixed point;
* ``½∇V(u)ᵀ f(u) = (P u)ᵀ f(u) ≤ −m(u)``, ``m(u) = V(u) (δ + (δ₀ − δ) exp(−‖u‖²/ρ²))``, at
  constraint points ``u_c`` that fill the disc ``‖u‖ ≤ region`` (twice the demonstrations' reach
  by default) and at the demonstration samples. This is ``V̇ ≤ −2 (δ …) V``: where it holds,
  ``√V`` shrinks at least as ``exp(−δ t)`` (``exp(−δ₀ t)`` near the target), so the margin is a
  guaranteed convergence *rate*, not only a sign, and the motion cannot crawl into the target.
  (A constant margin ``−δ`` as in Lemme 2014 cannot hold near the target: ``f(0) = 0`` makes
  ``∇Vᵀf`` vanish there quadratically. Scaling the margin with ``V`` is our choice.)
* ``(P d)ᵀ J d ≤ −δ₀ dᵀPd`` for 36 unit directions ``d``, with ``J = W_out diag(h'(0)) W_in`` the
  Jacobian at the target: the same rate for the linearization, which governs the last millimetre,
  where the sampled constraints above vanish.

Sampled constraints do not prove the inequality between the samples (METHODS.md), so fitting
checks it on a grid eight times denser (plus rings close to the target) and integrates the field
as the benchmark does (explicit Euler at the shape's ``dt``) from the demonstrations' starts and
from rings of starts around them; points where the check fails, and points along motions that miss
the end rule (1 mm, 1 mm/s, 3 × the shortest demonstration, SPEC §4.3), become constraints — the
latter with a margin that doubles every round — for up to ``refine_rounds`` rounds. What the last
round leaves is recorded in ``fit_info``. Outside the disc ``‖u‖ ≤ region`` nothing is constrained:
starts farther than ``region · s`` from the target have no guarantee.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from armbench.data import Shape
from armbench.errors import ConfigError, MethodError
from armbench.methods.base import Method, Positive, register

__all__ = ["LYAPUNOV_CANDIDATES", "QP_SOLVERS", "NiVF", "default_qp_solver", "fit_quadratic_candidate"]

#: QP back-ends in order of preference; the first one ``qpsolvers`` has installed is used.
QP_SOLVERS = ("daqp", "quadprog", "clarabel", "proxqp", "osqp")

#: Lyapunov candidates: ``quadratic`` is ``V = uᵀu`` (Lemme 2014); ``learned`` is ``V = uᵀPu``
#: with ``P`` fitted to the demonstrations (a quadratic data-driven candidate, Neumann 2013).
LYAPUNOV_CANDIDATES = ("quadratic", "learned")

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def default_qp_solver(requested: str | None = None) -> str:
    """The QP back-end to use: ``requested`` if installed, else the first installed of :data:`QP_SOLVERS`.

    Raises:
        ConfigError: ``requested`` is not an installed ``qpsolvers`` back-end.
        MethodError: ``qpsolvers`` has none of :data:`QP_SOLVERS`.
    """
    import qpsolvers

    installed = list(qpsolvers.available_solvers)
    if requested is not None:
        if requested not in installed:
            raise ConfigError(
                f"QP solver {requested!r} is not installed for qpsolvers; installed: "
                f"{', '.join(installed) or 'none'} (or solver=None to pick one)"
            )
        return requested
    for name in QP_SOLVERS:
        if name in installed:
            return name
    raise MethodError(
        f"NiVF needs one of the QP solvers {', '.join(QP_SOLVERS)} for qpsolvers; installed: "
        f"{', '.join(installed) or 'none'}. Install one, e.g. `pip install qpsolvers[daqp]`"
    )


def _sunflower(n: int, radius: float, phase: float = 0.0) -> np.ndarray:
    """``n`` points spread evenly over the disc of ``radius`` (Vogel's spiral), shape (n, 2)."""
    i = np.arange(n) + 0.5
    r = radius * np.sqrt(i / n)
    a = i * _GOLDEN_ANGLE + phase
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _rings(radii: np.ndarray, n_angles: int, phase: float = 0.0) -> np.ndarray:
    """Points on circles of the given radii, ``n_angles`` per circle, shape (len(radii)·n, 2)."""
    a = phase + 2 * np.pi * np.arange(n_angles) / n_angles
    ring = np.column_stack([np.cos(a), np.sin(a)])  # (n, 2)
    return (np.asarray(radii)[:, None, None] * ring[None]).reshape(-1, 2)


@register("nivf")
class NiVF(Method):
    """Neurally imprinted vector field: an ELM ``ė = W_out σ(W_in e + b)`` with Lyapunov constraints.

    Stateless and first-order: ``reset`` does nothing, ``velocity`` depends on ``x − target`` only.

    Args:
        n_hidden: ``R``, the number of hidden units. 100 as in Lemme et al. 2014: enough for the
            LASA shapes, and the QP (``2R`` variables) stays small.
        reg: ridge penalty on ``W_out``, relative to the mean squared normalized velocity error
            [1/s²]. Small: the constraints, not the penalty, keep the field tame away from the data.
        delta: ``δ`` [1/s], the guaranteed rate away from the target. ``None`` (the default) sets
            it from the data, ``δ = ln(2 d₀ / 1 mm) / (3 τ)`` with ``d₀`` the largest start distance
            [mm] and ``τ`` the mean duration [s]: a start twice as far out as any demonstration's
            then reaches 1 mm within the benchmark's 3 τ on the margin alone, while the
            demonstrations (mostly much faster) are bent by it as little as possible. Larger
            values converge faster and follow curved shapes worse.
        delta_target: ``δ₀`` [1/s], the guaranteed rate near the target (at least ``δ``). LASA
            demonstrations approach the target at 4–13 /s; 2 /s is half the slowest of them, so it
            hardly bends them, and it takes the last millimetres, where the end rule also asks for
            a speed below 1 mm/s, in about a second at worst.
        target_radius: ``ρ``, where ``δ₀`` holds, in units of ``s`` (0.1: about 3–6 mm on LASA).
        region: the constrained disc's radius in units of ``s`` (2: the benchmark's displaced
            starts, up to 3 σ, stay within about 1.3).
        n_constraints: number of constraint points spread evenly over that disc (Vogel's spiral)
            before the refinement adds more.
        n_train: number of demonstration samples the regression uses (evenly subsampled from all
            7 × 1000).
        slope: ``(a_min, a_max)``, the range of the hidden units' input slopes (per unit of
            ``u``): each unit is a tanh ridge with a random direction, a slope drawn uniformly in
            that range, and its transition line through a random point of the constrained disc
            (our stand-in for the intrinsic-plasticity tuning of Lemme 2014).
        refine_rounds: at most this many rounds of adding constraints where the check fails.
        solver: the ``qpsolvers`` back-end; ``None`` picks the first installed of
            :data:`QP_SOLVERS`.
        lyapunov: the candidate ``V``: ``"quadratic"`` is ``uᵀu`` (Lemme 2014); ``"learned"`` is
            ``uᵀPu`` with ``P`` fitted so that the demonstrations climb it least (see
            :func:`fit_quadratic_candidate`) — a simple data-driven candidate after Neumann et al.
            2013, which lets shapes that swing away from the target be followed more closely.
        seed: seeds ``np.random.default_rng`` for ``W_in`` and ``b``, the only random draw;
            fitting is deterministic.

    Attributes:
        W_in: (R, 2) input weights; b: (R,) biases; W_out: (2, R) learned readout [1/s].
        P: (2, 2) the Lyapunov candidate's matrix. scale: ``s`` [mm].
        rate, rate_target: the ``δ`` and ``δ₀`` used [1/s].
        fit_info: the solver, refinement rounds, constraint count, and what the last check
            left: ``violations`` (check points short of half the margin) and ``unfinished``
            (test motions that missed the end rule).
    """

    state_keys = ("W_in", "b", "W_out", "P", "scale", "rate", "rate_target", "fit_info")
    bounds: ClassVar[dict[str, Positive]] = {
        "n_hidden": Positive(minimum=2, or_equal=True, store=int),
        "reg": Positive(or_equal=True, store=float),
        "delta": Positive(store=float),
        "delta_target": Positive(store=float),
        "target_radius": Positive(store=float),
        "region": Positive(minimum=1, or_equal=True, store=float),
        "n_constraints": Positive(minimum=8, or_equal=True, store=int),
        "n_train": Positive(minimum=8, or_equal=True, store=int),
        "refine_rounds": Positive(or_equal=True, store=int),
        "seed": Positive(or_equal=True, store=int),
    }

    def __init__(
        self,
        n_hidden: int = 100,
        reg: float = 1e-4,
        delta: float | None = None,
        delta_target: float = 2.0,
        target_radius: float = 0.1,
        region: float = 2.0,
        n_constraints: int = 600,
        n_train: int = 1000,
        slope: tuple[float, float] | list[float] = (1.0, 6.0),
        refine_rounds: int = 8,
        solver: str | None = None,
        lyapunov: str = "quadratic",
        seed: int = 0,
    ) -> None:
        if lyapunov not in LYAPUNOV_CANDIDATES:
            raise ConfigError(f"unknown lyapunov {lyapunov!r}; valid: {', '.join(LYAPUNOV_CANDIDATES)}")
        try:
            pair = [float(a) for a in slope]
        except (TypeError, ValueError):
            pair = []
        if len(pair) != 2 or not 0 < pair[0] <= pair[1]:
            raise ConfigError(f"slope must be (a_min, a_max) with 0 < a_min <= a_max, got {slope!r}")
        self._store_hyperparameters(locals())
        self.slope = pair
        self.W_in = np.zeros((0, 2))  # (R, 2), per unit of u
        self.b = np.zeros(0)  # (R,)
        self.W_out = np.zeros((2, 0))  # (2, R) [1/s]
        self.scale = float("nan")  # s [mm]
        self.rate = float("nan")  # δ [1/s] actually used
        self.rate_target = float("nan")  # δ₀ [1/s] actually used
        self.P = np.eye(2)  # (2, 2), V(u) = uᵀPu
        self.fit_info: dict[str, Any] = {}
        self._readout: tuple[np.ndarray, ...] | None = None  # velocity's constants (from W_in, b, W_out)

    # ------------------------------------------------------------------------------- network
    def _hidden(self, u: np.ndarray) -> np.ndarray:
        """Hidden states for normalized states ``u`` (K, 2): shape (K, R)."""
        return np.tanh(u @ self.W_in.T + self.b)

    def _field(self, u: np.ndarray) -> np.ndarray:
        """Normalized velocity ``f(u)`` (K, 2) [1/s]."""
        return self._hidden(u) @ self.W_out.T

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        """Velocity for a batch of states. x, target: (K, 2) [mm] -> (K, 2) [mm/s]."""
        if not self.W_out.size:
            raise MethodError("NiVF.velocity called before fit")
        e = np.asarray(x, dtype=float) - np.asarray(target, dtype=float)  # (K, 2)
        if self._readout is None:
            # 2 W_inᵀ and 2 b (doubling is exact), W_outᵀ as _field uses it
            self._readout = (2.0 * self.W_in.T, 2.0 * self.b, self.W_out.T)
        w2, b2, w_out = self._readout
        a = (e / self.scale) @ w2  # 2 (W_in u + b), to the bit twice what _hidden takes tanh of
        a += b2
        return self.scale * (_tanh_of_half(a) @ w_out)

    # ------------------------------------------------------------------------------- fitting
    def _margin(self, u: np.ndarray) -> np.ndarray:
        """``m(u) = V(u) (δ + (δ₀ − δ) exp(−‖u‖² / ρ²))`` for points ``u`` (M, 2): shape (M,)."""
        r2 = np.einsum("md,md->m", u, u)
        boost = (self.rate_target - self.rate) * np.exp(-r2 / self.target_radius**2)
        return np.einsum("md,de,me->m", u, self.P, u) * (self.rate + boost)

    def fit(self, shape: Shape) -> NiVF:
        """Learn ``W_out`` from the demonstrations of ``shape`` (deterministic)."""
        self._readout = None
        target = shape.target
        pos = [d.pos - target for d in shape.demos]
        self.scale = s = float(max(np.linalg.norm(p, axis=1).max() for p in pos))
        if not s > 0:
            raise MethodError(f"shape {shape.name!r}: the demonstrations never leave the target")
        d0 = max(float(np.linalg.norm(p[0])) for p in pos)
        tau = shape.mean_duration
        self.rate = self.delta if self.delta is not None else math.log(max(2 * d0, 2.0)) / (3 * tau)
        self.rate_target = max(self.rate, self.delta_target)

        # training pairs (u, u̇), evenly subsampled over all demonstrations
        U = np.concatenate(pos) / s  # (N, 2)
        Y = np.concatenate([d.vel for d in shape.demos]) / s  # (N, 2) [1/s]
        keep = np.unique(np.linspace(0, len(U) - 1, min(self.n_train, len(U))).round().astype(int))
        U, Y = U[keep], Y[keep]

        # random hidden layer: tanh ridges through random points of the constrained disc
        rng = np.random.default_rng(self.seed)
        R = self.n_hidden
        angle = rng.uniform(0, 2 * np.pi, R)
        a = rng.uniform(self.slope[0], self.slope[1], R)
        radius = self.region * np.sqrt(rng.uniform(0, 1, R))
        centre = radius[:, None] * _unit(rng.uniform(0, 2 * np.pi, R))  # (R, 2)
        self.W_in = a[:, None] * _unit(angle)  # (R, 2)
        self.b = -np.einsum("rd,rd->r", self.W_in, centre)  # (R,)

        self.P = np.eye(2) if self.lyapunov == "quadratic" else fit_quadratic_candidate(U, Y)

        H = self._hidden(U)  # (N, R)
        Q = np.kron(np.eye(2), H.T @ H / len(U) + self.reg * np.eye(R))  # (2R, 2R)
        q = -np.concatenate([H.T @ Y[:, 0], H.T @ Y[:, 1]]) / len(U)  # z = [W_out[0], W_out[1]]
        h0 = np.tanh(self.b)
        A = np.kron(np.eye(2), h0[None])  # (2, 2R): W_out h(0) = 0
        # Jacobian at the target J = W_out diag(h'(0)) W_in: (Pd)ᵀJd = Σ_i (Pd)_i W_out[i]·(g d)
        g = (1 - h0**2)[:, None] * self.W_in  # (R, 2)
        dirs = _unit(np.pi * np.arange(36) / 36)  # (36, 2); (Pd)ᵀJd is even in d
        gd = dirs @ g.T  # (36, R)
        Pd = dirs @ self.P  # (36, 2)
        G_lin = np.concatenate([Pd[:, :1] * gd, Pd[:, 1:] * gd], axis=1)  # (36, 2R)
        h_lin = -self.rate_target * np.einsum("md,md->m", Pd, dirs)

        points = np.concatenate([_sunflower(self.n_constraints, self.region), U])
        factor = np.ones(len(points))  # margin multiplier per point
        check = np.concatenate(
            [
                _sunflower(8 * self.n_constraints, self.region, phase=1.0),
                _rings(np.geomspace(1e-3, 0.2, 16), 24, phase=0.1),
            ]
        )
        solver = default_qp_solver(self.solver)
        info: dict[str, Any] = {"solver": solver}
        self.fit_info = info
        for round_ in range(self.refine_rounds + 1):
            G_pts, h_pts = self._lyapunov_rows(points, factor)
            G = np.vstack([G_pts, G_lin])
            h = np.concatenate([h_pts, h_lin])
            self.W_out = _solve_qp(Q, q, G, h, A, solver, shape.name).reshape(2, R)
            bad = self._violations(check)
            stuck = self._unfinished(shape)
            info["rounds"] = round_
            if round_ == self.refine_rounds or not (len(bad) or len(stuck)):
                break
            # where the check fails, demand the margin; along the paths of motions that miss
            # the end rule, demand a margin that doubles with every round (up to 16×)
            points = np.concatenate([points, bad, stuck])
            boost = min(2.0 ** (round_ + 1), 16.0)
            factor = np.concatenate([factor, np.ones(len(bad)), np.full(len(stuck), boost)])
        info["n_constraints"] = len(points)
        info["violations"] = len(bad)
        info["unfinished"] = int(len(stuck) // _STALL_POINTS)
        return self

    def _lyapunov_rows(self, u: np.ndarray, factor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``G z ≤ h`` of ``(P u)ᵀ W_out h(u) ≤ −factor · m(u)`` for points ``u`` (M, 2)."""
        Hc = self._hidden(u)  # (M, R)
        Pu = u @ self.P  # (M, 2), ½∇V
        G = np.concatenate([Pu[:, :1] * Hc, Pu[:, 1:] * Hc], axis=1)  # (M, 2R)
        return G, -factor * self._margin(u)

    def _violations(self, u: np.ndarray, tol: float = 0.5) -> np.ndarray:
        """Points of ``u`` (M, 2) where ``(P u)ᵀ f(u) > −tol · m(u)``: half the margin is lost."""
        lhs = np.einsum("md,md->m", u @ self.P, self._field(u))
        return u[lhs > -tol * self._margin(u)]

    def _unfinished(self, shape: Shape) -> np.ndarray:
        """Points on the paths of motions that miss the benchmark's end rule, normalized.

        Integrates the field with explicit Euler at ``shape.dt`` for three times the shortest
        demonstration from the demonstrations' starts and from rings of starts at 1 and 1.4
        times the demonstrations' reach; a motion finishes when it is within 1 mm of the target
        with a speed below 1 mm/s (SPEC §4.3). Returns ``_STALL_POINTS`` points spread along
        each unfinished path, shape (M, 2).
        """
        s = self.scale
        starts = np.concatenate(
            [
                np.array([d.start - shape.target for d in shape.demos]) / s,
                _rings(np.array([1.0, 1.4]), 48),
            ]
        )
        starts = starts[np.linalg.norm(starts, axis=1) <= self.region]
        n = int(np.ceil(3 * min(d.duration for d in shape.demos) / shape.dt))
        u = starts.copy()  # (K, 2)
        active = np.arange(len(u))  # motions not yet finished
        path = np.empty((n, *u.shape))
        for i in range(n):
            v = self._field(u[active])
            path[i] = u
            finished = (np.linalg.norm(u[active], axis=1) * s < 1.0) & (np.linalg.norm(v, axis=1) * s < 1.0)
            active, v = active[~finished], v[~finished]
            if not len(active):
                return np.zeros((0, 2))
            u[active] += shape.dt * v
        pick = np.linspace(0, n - 1, _STALL_POINTS).round().astype(int)
        return path[pick][:, active].transpose(1, 0, 2).reshape(-1, 2)


#: points of an unfinished path that the refinement adds as constraints
_STALL_POINTS = 10


def fit_quadratic_candidate(U: np.ndarray, Y: np.ndarray, max_ratio: float = 5.0) -> np.ndarray:
    """The ``P`` of ``V = uᵀPu`` that the demonstrations climb least, shape (2, 2).

    ``P = Rot(θ) diag(1, κ) Rot(θ)ᵀ`` with ``κ ∈ [1, max_ratio]``, chosen on a grid (24 × 36) to
    minimize the mean of ``max(0, cos∠(P u, u̇))²`` over the demonstration samples ``(u, u̇)`` —
    how much the demonstrated velocities point uphill (the violation measure of Khansari-Zadeh &
    Billard 2014) — with a small preference for round ``P``. A positive-definite quadratic is the
    simplest data-driven candidate; Neumann et al. 2013 learn a network-shaped one.

    Args:
        U: normalized positions, shape (N, 2).
        Y: normalized velocities, shape (N, 2) [1/s].
    """
    moving = np.linalg.norm(Y, axis=1) > 1e-9
    U, Y = U[moving], Y[moving]
    Yn = Y / np.linalg.norm(Y, axis=1, keepdims=True)
    best, best_P = np.inf, np.eye(2)
    for kappa in np.geomspace(1.0, max_ratio, 24):
        for theta in np.pi * np.arange(36) / 36:
            c, s = math.cos(theta), math.sin(theta)
            rot = np.array([[c, -s], [s, c]])
            P = rot @ np.diag([1.0, kappa]) @ rot.T
            Pu = U @ P
            cos = np.einsum("nd,nd->n", Pu, Yn) / np.maximum(np.linalg.norm(Pu, axis=1), 1e-12)
            cost = np.mean(np.maximum(cos, 0.0) ** 2) + 1e-3 * math.log(kappa)
            if cost < best - 1e-12:
                best, best_P = cost, P
    return best_P


def _tanh_of_half(a: np.ndarray) -> np.ndarray:
    """``tanh(a / 2) = 1 − 2 / (exp(a) + 1)``, written over ``a``.

    numpy's ``tanh`` costs four times its ``exp`` here (scalar libm). The identity agrees with it to
    a few units of 10⁻¹⁶ (absolute; relative where ``|tanh| ≥ ½``), well below the rounding of the
    readout's sum. ``a`` is clipped to ±80, where both are ±1 to the bit, so ``exp`` neither
    overflows nor underflows.
    """
    np.clip(a, -80.0, 80.0, out=a)
    np.exp(a, out=a)
    a += 1.0
    np.divide(2.0, a, out=a)
    return np.subtract(1.0, a, out=a)


def _unit(angle: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(angle), np.sin(angle)])


def _solve_qp(
    Q: np.ndarray,
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    A: np.ndarray,
    solver: str,
    name: str,
) -> np.ndarray:
    """``argmin ½ zᵀQz + qᵀz`` subject to ``G z ≤ h`` and ``A z = 0``."""
    from qpsolvers import solve_qp

    z = solve_qp(Q, q, G, h, A, np.zeros(len(A)), solver=solver)
    if z is None or not np.all(np.isfinite(z)):
        raise MethodError(
            f"NiVF on shape {name!r}: the constrained regression has no solution with solver "
            f"{solver!r}; lower delta, enlarge n_hidden, or shrink region"
        )
    return np.asarray(z, dtype=float)
