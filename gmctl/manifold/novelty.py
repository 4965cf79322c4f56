"""Novelty of an experience under the current manifold, and its new-sample count (Eq. 6).

Algorithm 1, line 9 (with the factor beta that the printed Eq. 6 lost)::

    N_r = max(beta |M_M| / |M_E| * (1 / (rho m) - I(Theta_E)), 0)
    I(Theta_E) = integral over C of g(Theta | Theta_E, sigma I) p(Theta | Omega) dTheta
               = sum_k w_k N(Theta_E; mu_k, Sigma_k + sigma I)

I is a density per unit of d-D joint volume (rad^-d), not a probability mass;
the defaults of beta, rho and sigma are chosen with that in mind
(docs/manifold-defaults.md). N_r is rounded down: Alg. 1 needs a whole number
of samples and flooring never exceeds the budget the formula sets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from gmctl.errors import InputError
from gmctl.manifold.gmm import Mixture


def _check_positive(name: str, value: Any) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a positive number; got {value}")
    return value


def log_neighbourhood_integral(theta_e: npt.ArrayLike, mixture: Mixture, sigma: float) -> np.ndarray:
    """log I(Theta_E) for each experience (see :func:`neighbourhood_integral`).

    Parameters
    ----------
    theta_e : array_like, shape (n, d)
    mixture : Mixture
    sigma : float
        Variance (rad^2) on the diagonal of the neighbourhood Gaussian.

    Returns
    -------
    ndarray, shape (n,)
    """
    sigma = _check_positive("sigma", sigma)
    theta_e = np.atleast_2d(np.asarray(theta_e, dtype=float))
    # The integral of a product of two Gaussians: a Gaussian with summed covariances.
    return mixture.convolved(sigma).log_pdf(theta_e)


def neighbourhood_integral(theta_e: npt.ArrayLike, mixture: Mixture, sigma: float) -> np.ndarray:
    """The integral of Eq. 6 in closed form: sum_k w_k N(Theta_E; mu_k, Sigma_k + sigma I).

    Computed in log space (log-sum-exp over components), then exponentiated.

    Parameters
    ----------
    theta_e : array_like, shape (n, d)
        Experiences Theta_E.
    mixture : Mixture
        The manifold's GMM p(Theta | Omega).
    sigma : float
        Variance (rad^2) on the diagonal of g = N(Theta_E, sigma I).

    Returns
    -------
    ndarray, shape (n,)
        I(Theta_E), a density (rad^-d).
    """
    return np.exp(log_neighbourhood_integral(theta_e, mixture, sigma))


def new_sample_counts(integral: npt.ArrayLike, n_manifold: int, n_experiences: int, beta: float, rho: float, m: int) -> np.ndarray:
    """N_r of Alg. 1 line 9 for each experience, floored and clipped at 0.

    Parameters
    ----------
    integral : array_like, shape (n,)
        I(Theta_E) from :func:`neighbourhood_integral`.
    n_manifold : int
        |M_M|, the current number of manifold samples.
    n_experiences : int
        |M_E|, the number of experiences of this dream.
    beta : float
        Evolution speed (> 0).
    rho : float
        Relaxation (>= beta).
    m : int
        Number of components of the GMM.

    Returns
    -------
    ndarray of int64, shape (n,)

    Raises
    ------
    InputError
        beta or rho not positive, rho < beta, counts not positive, or a negative integral.
    """
    beta = _check_positive("beta", beta)
    rho = _check_positive("rho", rho)
    if rho < beta:
        raise InputError(f"rho ({rho:g}) must be at least beta ({beta:g}) (paper Sec. III-B); raise rho or lower beta")
    for name, value in (("n_manifold", n_manifold), ("n_experiences", n_experiences), ("m", m)):
        if int(value) != value or int(value) < 1:
            raise InputError(f"{name} must be a positive whole number; got {value}")
    integral = np.asarray(integral, dtype=float)
    if np.any(~np.isfinite(integral)) or np.any(integral < 0):
        raise InputError("neighbourhood integrals must be finite and non-negative")
    raw = beta * int(n_manifold) / int(n_experiences) * (1.0 / (rho * int(m)) - integral)
    return np.floor(np.maximum(raw, 0.0)).astype(np.int64)
