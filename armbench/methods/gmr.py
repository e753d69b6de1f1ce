"""Plain Gaussian mixture regression of the velocity field, ``ė = E[ė | e]`` (SPEC §8).

A GMM over ``[e; ė]`` (``e = x − target``) is fitted by EM, and the velocity is its conditional
mean (Calinon 2016; the unconstrained estimate that SEDS, Khansari-Zadeh & Billard 2011, starts
from). Symbols: ``K`` components, priors ``π_k``, means ``μ_k``, covariances ``Σ_k``.

There is no stability guarantee: spurious attractors, a non-zero velocity at the target and
divergence far from the data are expected. That is what makes it the contrast to SEDS and CLF-DM.
One choice of ours: the target enters the data as a rest point (``rest_weight``, see
:func:`armbench.methods.gmm.fit_velocity_gmm`), because the demonstrations' final rest is a single
sample each and without it the regression carries the approach velocity through the target (on
LASA, textbook GMR then beats the straight line on 21–24 shapes of 30, with it on 26–29 depending
on the seed). It changes the data, not the model: nothing is guaranteed.
"""

from __future__ import annotations

import numpy as np

from armbench.data import Shape
from armbench.methods.base import register
from armbench.methods.gmm import MixtureVelocity


@register("gmr")
class GMR(MixtureVelocity):
    """Gaussian mixture regression ``e → ė``.

    Args:
        n_components: ``K``, the number of Gaussians.
        reg: added to every covariance's diagonal during EM, in units of each dimension's data
            variance.
        seed: seeds the k-means++ initialization of EM (the only randomness).
        subsample: learn from every this many samples of each demonstration.
        rest_weight: extra rest samples ``(e, ė) = (0, 0)`` at the target, as a fraction of the
            data (see :func:`armbench.methods.gmm.fit_velocity_gmm`); 0 is textbook GMR.

    Attributes:
        priors: ``π``, shape (K,).
        means: ``μ``, shape (K, 4): ``[e [mm]; ė [mm/s]]``.
        covs: ``Σ``, shape (K, 4, 4).
    """

    state_keys = ("priors", "means", "covs")

    def __init__(
        self,
        n_components: int = 7,
        reg: float = 1e-3,
        seed: int = 0,
        subsample: int = 5,
        rest_weight: float = 0.03,
    ) -> None:
        self._store_hyperparameters(locals())
        self._init_mixture()

    def fit(self, shape: Shape) -> GMR:
        self._fit_mixture(shape)
        return self

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        return self._gmr()(np.asarray(x, dtype=float) - target)
