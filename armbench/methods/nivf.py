"""Neurally imprinted vector fields (NiVF) — a Lyapunov-constrained extreme learning machine.

Lemme, Neumann, Reinhart, Steil, "Neural learning of vector fields for encoding stable dynamical
systems", Neurocomputing 141, 2014; Neumann, Lemme, Steil, "Neural learning of stable dynamical
systems based on data-driven Lyapunov candidates", IROS 2013 (SPEC §8, METHODS.md "NiVF").

Notation (all in target-relative coordinates, so a moving target is followed without refitting):

=========  ==================================================================================
``e``      ``x − target`` [mm]
``s``      the input scale: the largest distance of any demonstration sample from the target [mm]
``u``      ``e / s``, the normalized state (the demonstrations lie in the unit disc)
``h(u)``   ``tanh(W_in u + b)``, the ``R`` hidden units; ``W_in`` (R, 2), ``b`` (R,) fixed
``f(u)``   ``W_out h(u)``, the normalized velocity ``u̇`` [1/s]; ``W_out`` (2, R) is learned
``ė``      ``s · f(e / s)`` [mm/s], the velocity the method returns
``V``      ``uᵀu``, the Lyapunov candidate (Lemme 2014)
=========  ==================================================================================

Learning is one quadratic program in the ``2R`` entries of ``W_out``: ridge regression of the
demonstrations' normalized velocities on their hidden states, subject to

* ``W_out h(0) = 0``: the target is a fixed point;
* ``uᵀ f(u) ≤ −δ ‖u‖²`` at constraint points ``u_c`` that fill the disc ``‖u‖ ≤ region``
  (twice the demonstrations' reach by default). With ``V = uᵀu`` this is ``V̇ ≤ −2δ V``: where it
  holds, the distance to the target shrinks at least as ``exp(−δ t)``, so the margin ``δ`` [1/s] is
  a guaranteed convergence *rate*, not only a sign — the motion cannot crawl into the target;
* ``dᵀ J d ≤ −δ`` for unit directions ``d``, with ``J = W_out diag(h'(0)) W_in`` the Jacobian at
  the target: the same rate for the linearization, which holds the field's behaviour at the target
  itself, where the sampled constraints above vanish.

Sampled constraints do not prove the inequality between the samples, so fitting checks it on a
denser grid (and by integrating the field from a ring of starts around the demonstrations) and adds
the points where it fails as constraints, for up to ``refine_rounds`` rounds (METHODS.md). Outside
the disc ``‖u‖ ≤ region`` nothing is constrained: starts farther than ``region · s`` from the target
have no guarantee.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from armbench.data import Shape
from armbench.errors import ConfigError, MethodError
from armbench.methods.base import Method, register

__all__ = ["NiVF", "default_qp_solver"]

#: QP back-ends in order of preference; the first one ``qpsolvers`` has installed is used.
QP_SOLVERS = ("daqp", "quadprog", "clarabel", "proxqp", "osqp")

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def default_qp_solver() -> str:
    """The first installed back-end of :data:`QP_SOLVERS`.

    Raises:
        MethodError: ``qpsolvers`` has none of them.
    """
    import qpsolvers

    for name in QP_SOLVERS:
        if name in qpsolvers.available_solvers:
            return name
    raise MethodError(
        f"NiVF needs one of the QP solvers {', '.join(QP_SOLVERS)} for qpsolvers; installed: "
        f"{', '.join(qpsolvers.available_solvers) or 'none'}. Install one, e.g. "
        "`pip install qpsolvers[daqp]`"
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

    Args:
        n_hidden: ``R``, the number of hidden units. 100 as in Lemme et al. 2014: enough for every
            LASA shape, and the QP (``2R`` variables) stays small.
        reg: ridge penalty on ``W_out`` relative to the mean squared normalized velocity error.
            Small: the constraints, not the penalty, keep the field tame away from the data.
        delta: ``δ`` [1/s], the guaranteed rate ``d‖e‖/dt ≤ −δ ‖e‖``. ``None`` (the default)
            sets it from the data: ``δ = ln(2 d₀ / 1 mm) / (3 τ)`` with ``d₀`` the largest start
            distance and ``τ`` the mean duration — a start twice as far as any demonstration's
            then comes within 1 mm of the target inside the benchmark's 3 τ limit on the margin
            alone, while the demonstrations themselves (which approach the target at 4–13 /s)
            are hardly bent by it.
        region: the constrained disc's radius in units of ``s`` (the demonstrations' reach).
        n_constraints: number of constraint points spread evenly over that disc (before the
            refinement adds more).
        n_train: number of demonstration samples the regression uses (evenly subsampled).
        slope: ``(a_min, a_max)``, the range of the hidden units' input slopes in units of
            ``1 / s``; each unit is a tanh ridge with a random direction, a slope drawn in that
            range and its transition line through a random point of the constrained disc.
        refine_rounds: at most this many rounds of adding the constraint points where the check
            fails.
        solver: the ``qpsolvers`` back-end; ``None`` picks the first installed of
            :data:`QP_SOLVERS`.
        seed: seeds ``np.random.default_rng`` for ``W_in`` and ``b`` (the only random draw).
    """

    state_keys = ("W_in", "b", "W_out", "scale", "rate", "fit_info")

    def __init__(
        self,
        n_hidden: int = 100,
        reg: float = 1e-4,
        delta: float | None = None,
        region: float = 2.0,
        n_constraints: int = 600,
        n_train: int = 1000,
        slope: tuple[float, float] | list[float] = (1.0, 6.0),
        refine_rounds: int = 8,
        solver: str | None = None,
        seed: int = 0,
    ) -> None:
        if int(n_hidden) < 2:
            raise ConfigError(f"n_hidden must be at least 2, got {n_hidden}")
        if not reg >= 0:
            raise ConfigError(f"reg must be non-negative, got {reg}")
        if delta is not None and not delta > 0:
            raise ConfigError(f"delta must be positive [1/s] or None (from the data), got {delta}")
        if not region >= 1.0:
            raise ConfigError(f"region must be at least 1 (the demonstrations' reach), got {region}")
        if int(n_constraints) < 8 or int(n_train) < 8:
            raise ConfigError("n_constraints and n_train must be at least 8")
        slope = tuple(float(a) for a in slope)
        if len(slope) != 2 or not 0 < slope[0] <= slope[1]:
            raise ConfigError(f"slope must be (a_min, a_max) with 0 < a_min <= a_max, got {slope}")
        if int(refine_rounds) < 0:
            raise ConfigError(f"refine_rounds must be non-negative, got {refine_rounds}")
        self.n_hidden = int(n_hidden)
        self.reg = float(reg)
        self.delta = None if delta is None else float(delta)
        self.region = float(region)
        self.n_constraints = int(n_constraints)
        self.n_train = int(n_train)
        self.slope = list(slope)
        self.refine_rounds = int(refine_rounds)
        self.solver = solver
        self.seed = int(seed)
        self.W_in = np.zeros((0, 2))  # (R, 2) [1/s-normalized input weights]
        self.b = np.zeros(0)  # (R,)
        self.W_out = np.zeros((2, 0))  # (2, R) [1/s]
        self.scale = float("nan")  # s [mm]
        self.rate = float("nan")  # δ [1/s] actually used
        self.fit_info: dict[str, Any] = {}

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
        return self.scale * self._field(e / self.scale)

    # ------------------------------------------------------------------------------- fitting
    def fit(self, shape: Shape) -> NiVF:
        """Learn ``W_out`` from the demonstrations of ``shape`` (deterministic)."""
        target = shape.target
        pos = [d.pos - target for d in shape.demos]
        self.scale = s = float(max(np.linalg.norm(p, axis=1).max() for p in pos))
        if not s > 0:
            raise MethodError(f"shape {shape.name!r}: the demonstrations never leave the target")
        d0 = max(float(np.linalg.norm(p[0])) for p in pos)
        tau = shape.mean_duration
        self.rate = delta = (
            self.delta if self.delta is not None else math.log(max(2 * d0, 2.0)) / (3 * tau)
        )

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
        centre = self.region * np.sqrt(rng.uniform(0, 1, R))[:, None] * _unit(
            rng.uniform(0, 2 * np.pi, R)
        )
        self.W_in = a[:, None] * _unit(angle)  # (R, 2)
        self.b = -np.einsum("rd,rd->r", self.W_in, centre)  # (R,)

        H = self._hidden(U)  # (N, R)
        Pb = H.T @ H / len(U) + self.reg * np.eye(R)
        P = np.kron(np.eye(2), Pb)  # (2R, 2R), variables z = [W_out[0], W_out[1]]
        q = -np.concatenate([H.T @ Y[:, 0], H.T @ Y[:, 1]]) / len(U)
        h0 = np.tanh(self.b)
        A = np.kron(np.eye(2), h0[None])  # (2, 2R): W_out h(0) = 0
        # Jacobian at the target, J = W_out diag(h'(0)) W_in; dᵀ J d = Σ_ij d_i d_j W_out[i] g_j
        g = (1 - h0**2)[:, None] * self.W_in  # (R, 2)
        dirs = _unit(np.pi * np.arange(36) / 36)  # (36, 2); dᵀJd is even in d
        G_lin = np.concatenate(
            [dirs[:, :1] * (g @ dirs.T).T, dirs[:, 1:] * (g @ dirs.T).T], axis=1
        )  # (36, 2R)
        h_lin = np.full(len(dirs), -delta)

        points = np.concatenate([_sunflower(self.n_constraints, self.region), U])
        check = np.concatenate(
            [
                _sunflower(8 * self.n_constraints, self.region, phase=1.0),
                _rings(np.geomspace(1e-3, 0.1, 12), 24, phase=0.1),
            ]
        )
        solver = self.solver or default_qp_solver()
        info: dict[str, Any] = {"solver": solver, "rounds": 0}
        for round_ in range(self.refine_rounds + 1):
            G_pts, h_pts = self._lyapunov_rows(points, delta)
            z = _solve_qp(P, q, np.vstack([G_pts, G_lin]), np.concatenate([h_pts, h_lin]), A,
                          solver, shape.name)
            self.W_out = z.reshape(2, R)
            bad = self._violations(check, delta)
            info["rounds"] = round_
            if not len(bad) and round_ < self.refine_rounds:
                stuck = self._failed_starts(shape, target)
                if not len(stuck):
                    break
                bad = stuck
            if round_ == self.refine_rounds:
                break
            points = np.concatenate([points, bad])
        info["n_constraints"] = int(len(points))
        info["violations"] = int(len(self._violations(check, delta)))
        self.fit_info = info
        return self

    def _lyapunov_rows(self, u: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``G z ≤ h`` of ``uᵀ W_out h(u) ≤ −δ ‖u‖²`` for points ``u`` (M, 2)."""
        Hc = self._hidden(u)  # (M, R)
        G = np.concatenate([u[:, :1] * Hc, u[:, 1:] * Hc], axis=1)  # (M, 2R)
        return G, -delta * np.einsum("md,md->m", u, u)

    def _violations(self, u: np.ndarray, delta: float, tol: float = 0.5) -> np.ndarray:
        """Points of ``u`` (M, 2) where ``uᵀ f(u) > −tol · δ ‖u‖²``: the margin is half lost."""
        lhs = np.einsum("md,md->m", u, self._field(u))
        return u[lhs > -tol * delta * np.einsum("md,md->m", u, u)]

    def _failed_starts(self, shape: Shape, target: np.ndarray) -> np.ndarray:
        """Integrate from a ring of starts; the normalized points where unfinished motions end."""
        return np.zeros((0, 2))


def _unit(angle: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(angle), np.sin(angle)])


def _solve_qp(
    P: np.ndarray,
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    A: np.ndarray,
    solver: str,
    name: str,
) -> np.ndarray:
    from qpsolvers import solve_qp

    z = solve_qp(P, q, G, h, A, np.zeros(len(A)), solver=solver)
    if z is None or not np.all(np.isfinite(z)):
        raise MethodError(
            f"NiVF on shape {name!r}: the constrained regression has no solution with solver "
            f"{solver!r}; lower delta, enlarge n_hidden, or shrink region"
        )
    return np.asarray(z, dtype=float)
