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
from armbench.errors import ConfigError, MethodError
from armbench.methods.base import Method, register
from armbench.methods.gmm import GMM, Regressor, fit_velocity_gmm, training_data


@register("gmr")
class GMR(Method):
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
        if n_components < 1:
            raise ConfigError(f"n_components must be at least 1, got {n_components}")
        if subsample < 1:
            raise ConfigError(f"subsample must be a positive integer, got {subsample}")
        if not reg >= 0:
            raise ConfigError(f"reg must be non-negative, got {reg}")
        if not rest_weight >= 0:
            raise ConfigError(f"rest_weight must be non-negative, got {rest_weight}")
        self.n_components = int(n_components)
        self.reg = float(reg)
        self.seed = int(seed)
        self.subsample = int(subsample)
        self.rest_weight = float(rest_weight)
        self.priors = self.means = self.covs = None
        self._regressor: Regressor | None = None

    def fit(self, shape: Shape) -> GMR:
        e, v = training_data(shape, self.subsample)
        rng = np.random.default_rng(self.seed)
        gmm = fit_velocity_gmm(e, v, self.n_components, rng, self.reg, self.rest_weight)
        self.priors, self.means, self.covs = gmm.priors, gmm.means, gmm.covs
        self._regressor = None
        return self

    def _gmr(self) -> Regressor:
        if self._regressor is None:
            if self.priors is None:
                raise MethodError("gmr velocity() called before fit(shape)")
            gmm = GMM(np.asarray(self.priors), np.asarray(self.means), np.asarray(self.covs))
            self._regressor = Regressor.from_gmm(gmm, n_in=2)
        return self._regressor

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        return self._gmr()(np.asarray(x, dtype=float) - target)
