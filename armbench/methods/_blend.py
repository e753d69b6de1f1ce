"""What the time-indexed methods (DMP, ProMP, TP-GMM) share: start blending and batch state.

METHODS.md, "Time-indexed methods on multi-model sets". A ``Multi_Models`` set holds two or three
shapes, each drawn from its own start region; a model averaged over all its demonstrations is none
of them. So each method learns one model per demonstration (TP-GMM: per start region) and, at
``reset``, blends them with Gaussian-kernel weights on the distance between the motion's start
and each demonstration's start, both relative to the target::

    β_kj ∝ exp(−‖(x₀_k − g_k) − (x₀_j − g_j)‖² / (2 σ²))        Σ_j β_kj = 1

Our reading of "the kernel width is the spread of the starts": ``σ`` is the spread of the starts
*within* their start region (pooled RMS distance to the region's mean start, at least
:data:`MIN_WIDTH`). The spread of all starts would mix the regions of a ``Multi_Models`` set:
on ``Multi_Models_1`` (spread 21.5 mm) a start of one region would give the other regions' demos
almost half its own weight. Start regions are the groups of starts that chain within
:data:`REGION_RADIUS` of the shape's span (single linkage): one region on every single-shape LASA
set, two or three on the ``Multi_Models`` sets.
"""

from __future__ import annotations

import numpy as np

from armbench.data import Shape
from armbench.errors import MethodError
from armbench.methods.base import Method

__all__ = [
    "MIN_WIDTH",
    "REGION_RADIUS",
    "Batch",
    "BlendedMethod",
    "blend_weights",
    "demo_starts",
    "kernel_width",
    "require_batch",
    "require_fitted",
    "start_regions",
]

#: Starts closer than this fraction of the shape's span belong to one start region.
REGION_RADIUS = 0.2
#: Smallest kernel width [mm]: demonstrations that start at one point still blend smoothly.
MIN_WIDTH = 1.0


def demo_starts(shape: Shape) -> np.ndarray:
    """Each demonstration's start relative to its own end, shape (J, 2) [mm]."""
    return np.array([d.start - d.end for d in shape.demos])


def start_regions(starts: np.ndarray, span: float) -> np.ndarray:
    """Group starts that chain within ``REGION_RADIUS · span`` of each other (single linkage).

    Args:
        starts: (J, 2) [mm].
        span: the shape's span ``l`` [mm].

    Returns:
        (J,) region labels 0, 1, ..., numbered in order of first appearance.
    """
    J = len(starts)
    near = np.linalg.norm(starts[:, None] - starts[None], axis=2) <= REGION_RADIUS * span
    labels = np.full(J, -1)
    region = 0
    for j in range(J):
        if labels[j] >= 0:
            continue
        members = near[j].copy()
        while True:  # grow the region to its closure under "near"
            grown = near[members].any(axis=0)
            if (grown == members).all():
                break
            members = grown
        labels[members] = region
        region += 1
    return labels


def kernel_width(starts: np.ndarray, labels: np.ndarray) -> float:
    """``σ``: the pooled RMS distance of the starts to their region's mean start [mm].

    Args:
        starts: (J, 2) [mm].
        labels: (J,) start regions from :func:`start_regions`.
    """
    dev = np.array([starts[j] - starts[labels == labels[j]].mean(axis=0) for j in range(len(starts))])
    return max(float(np.sqrt(np.mean(np.sum(dev**2, axis=1)))), MIN_WIDTH)


def blend_weights(starts: np.ndarray, start: np.ndarray, width: float) -> np.ndarray:
    """The kernel weights ``β`` of each motion over the demonstrations.

    Args:
        starts: the demonstrations' starts relative to their ends, (J, 2) [mm].
        start: the motions' starts relative to their targets, (K, 2) [mm].
        width: ``σ`` [mm].

    Returns:
        (K, J), rows summing to 1. Far from every demonstration the nearest ones take the weight
        (the exponent is shifted before normalizing, so no row underflows to 0/0).
    """
    d2 = np.sum((start[:, None, :] - starts[None, :, :]) ** 2, axis=2)  # (K, J)
    logw = -0.5 * d2 / width**2
    w = np.exp(logw - logw.max(axis=1, keepdims=True))
    return w / w.sum(axis=1, keepdims=True)


class Batch:
    """The bookkeeping every stateful method does for its K motions.

    Holds the batch size, the starts, the time of the previous ``velocity`` call, and checks the
    arrays a call receives.

    Args:
        method: the method's registry name, for messages.
        start: the motions' starts, (K, 2) [mm] (copied).
        target: their targets at reset, (K, 2) [mm].
    """

    def __init__(self, method: str, start: np.ndarray, target: np.ndarray) -> None:
        start = np.array(start, dtype=float)
        target = np.asarray(target, dtype=float)
        if start.ndim != 2 or start.shape[1] != 2 or target.shape != start.shape:
            raise MethodError(
                f"{method}.reset needs start and target of shape (K, 2); got {start.shape} and {target.shape}"
            )
        self.method = method
        self.K = start.shape[0]
        self.start = start
        self.t_prev = 0.0

    def step(self, x: np.ndarray, target: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Check a call's arrays and return ``(x, target, h)``, ``h = t − t_prev ≥ 0`` [s]."""
        x = np.asarray(x, dtype=float)
        target = np.asarray(target, dtype=float)
        if x.shape != (self.K, 2) or target.shape != (self.K, 2):
            raise MethodError(
                f"{self.method}.velocity got x {x.shape} and target {target.shape}; the batch "
                f"started by reset has K = {self.K}, so both must be ({self.K}, 2)"
            )
        h = max(float(t) - self.t_prev, 0.0)
        self.t_prev = max(float(t), self.t_prev)
        return x, target, h


def require_batch(batch: Batch | None, method: str) -> Batch:
    """The method's batch, or a :class:`MethodError` that says to call ``reset`` first."""
    if batch is None:
        raise MethodError(f"{method}.velocity called before reset(start, target)")
    return batch


def require_fitted(fitted: bool, method: str) -> None:
    """Raise :class:`MethodError` if the method has not been fitted (or loaded)."""
    if not fitted:
        raise MethodError(f"{method} is not fitted: call fit(shape) or load a trained module first")


class BlendedMethod(Method):
    """What DMP, ProMP and TP-GMM share: the start kernel's data, fitted and used at ``reset``.

    A subclass has a ``blend_width`` hyper-parameter and the fitted attributes ``durations``
    (``T_j``, (J,) [s]), ``starts`` (the demonstrations' starts relative to their ends, (J, 2)
    [mm]) and ``width`` (``σ`` [mm]), set by :meth:`_fit_blend`.
    """

    blend_width: float

    def _init_blend(self) -> None:
        """Mark the start kernel's data as not fitted and no batch as started."""
        self.durations: np.ndarray | None = None
        self.starts: np.ndarray | None = None
        self.width = float("nan")
        self._batch: Batch | None = None

    def _fit_blend(self, shape: Shape) -> np.ndarray:
        """Fit ``starts``, ``durations`` and ``width`` to ``shape``; returns the start regions (J,)."""
        self.starts = demo_starts(shape)
        regions = start_regions(self.starts, shape.span)
        self.width = self.blend_width * kernel_width(self.starts, regions)
        self.durations = np.array([d.duration for d in shape.demos])
        return regions

    def _start_batch(self, start: np.ndarray, target: np.ndarray, fitted: bool) -> tuple[Batch, np.ndarray]:
        """Check and start a batch of K motions: the :class:`Batch` and the weights ``β``, (K, J).

        Args:
            start: the motions' starts, (K, 2) [mm].
            target: their targets, (K, 2) [mm].
            fitted: whether the method's own parameters are fitted (or loaded).

        Raises:
            MethodError: the method is not fitted, or the arrays are not (K, 2).
        """
        require_fitted(fitted, self.name)
        batch = Batch(self.name, start, target)
        return batch, blend_weights(self.starts, batch.start - target, self.width)
