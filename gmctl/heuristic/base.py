"""The interface shared by the reachability heuristics, and their input checks.

A reachability heuristic maps the input of a grasp (its 6-D grasp code ``C(gamma)``
for R and the kd-tree baseline, or ``(C(gamma), r)`` for R*) to a hand configuration
``theta`` and a reachability score ``reach`` (larger is more reachable). Every
heuristic follows scikit-learn's estimator conventions and is stored as plain
arrays (never pickled)::

    model = Heuristic(...).fit(X, Y)          # X (N, p), Y (N, d)
    theta, reach = model.predict(X_query)     # (M, d), (M,)
    arrays = model.to_arrays()                # dict[str, np.ndarray]
    same = type(model).from_arrays(arrays)    # identical predictions
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Mapping

import numpy as np
import numpy.typing as npt

from gmctl.errors import InputError, InsufficientDataError, NotFittedError, StoreError

#: The heuristic kinds a planner can use: the forest R, the kd-tree baseline, R* (with its fall-back to R).
KINDS = ("forest", "kdtree", "rstar")


class Heuristic(ABC):
    """Base class of the reachability heuristics (forest R / R* and the kd-tree baseline)."""

    #: Version of the array layout written by :meth:`to_arrays`; :meth:`from_arrays`
    #: refuses other versions.
    FORMAT_VERSION = 1

    @abstractmethod
    def fit(self, X: npt.ArrayLike, Y: npt.ArrayLike) -> "Heuristic":
        """Learn the map from inputs ``X (N, p)`` to hand configurations ``Y (N, d)``."""

    @abstractmethod
    def predict(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Return ``theta (M, d)`` and ``reach (M,)`` (larger: more reachable) for ``X (M, p)``."""

    @abstractmethod
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The fitted model as a flat dict of numpy arrays (settings as 0-d arrays)."""

    @classmethod
    @abstractmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "Heuristic":
        """Rebuild a fitted model from :meth:`to_arrays` output."""

    @property
    def is_fitted(self) -> bool:
        """Whether :meth:`fit` (or :meth:`from_arrays`) has run."""
        return getattr(self, "n_features_in_", None) is not None

    def _check_is_fitted(self) -> None:
        if not self.is_fitted:
            raise NotFittedError(
                f"{type(self).__name__} is not fitted; call fit(X, Y) or from_arrays(...) first"
            )


def check_inputs(X: npt.ArrayLike, n_features: int | None = None, name: str = "X") -> np.ndarray:
    """Check a batch of heuristic inputs and return it as a C-contiguous float64 array.

    Parameters
    ----------
    X : array_like, shape (N, p) or (p,)
        Inputs; a single vector is treated as a batch of one.
    n_features : int, optional
        The number of input features the model was fitted with.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (N, p)

    Raises
    ------
    InputError
        If ``X`` is not numeric, not 1-D/2-D, has the wrong width or non-finite values.
    """
    try:
        array = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array of shape (N, p): {exc}") from None
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2:
        raise InputError(f"{name} must have shape (N, p), got an array of shape {array.shape}")
    if n_features is not None and array.shape[1] != n_features:
        raise InputError(
            f"{name} has {array.shape[1]} features per row but the model was fitted with "
            f"{n_features}; pass rows of {n_features} values"
        )
    if array.size and not np.all(np.isfinite(array)):
        bad = int(np.argwhere(~np.isfinite(array))[0, 0])
        raise InputError(f"{name} has a non-finite value in row {bad}; remove NaN/inf rows")
    return np.ascontiguousarray(array)


def check_training_data(X: npt.ArrayLike, Y: npt.ArrayLike, min_samples: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Check a training set and return it as float64 arrays.

    Parameters
    ----------
    X : array_like, shape (N, p)
        Inputs.
    Y : array_like, shape (N, d) or (N,)
        Outputs; a 1-D array is one output per row (d = 1).
    min_samples : int
        Fewest rows accepted.

    Returns
    -------
    X : numpy.ndarray, shape (N, p)
    Y : numpy.ndarray, shape (N, d)

    Raises
    ------
    InputError
        On malformed or mismatched arrays.
    InsufficientDataError
        With fewer than ``min_samples`` rows.
    """
    X = check_inputs(X, name="X")
    try:
        if np.ndim(Y) == 1:
            Y = np.reshape(Y, (-1, 1))
    except ValueError:
        pass  # ragged: check_inputs names the problem
    Y = check_inputs(Y, name="Y")
    if X.shape[0] != Y.shape[0]:
        raise InputError(
            f"X has {X.shape[0]} rows but Y has {Y.shape[0]}; pass one output row per input row"
        )
    if X.shape[0] < min_samples:
        raise InsufficientDataError(
            f"{X.shape[0]} training samples are too few: at least {min_samples} are needed"
        )
    if X.shape[1] == 0 or Y.shape[1] == 0:
        raise InputError("X and Y need at least one column each")
    return X, Y


def require_arrays(arrays: Mapping[str, np.ndarray], keys: Any, owner: str, version: int) -> None:
    """Refuse stored arrays with missing keys or another format version.

    Raises
    ------
    StoreError
        Naming the first missing key or the unknown version.
    """
    missing = [key for key in keys if key not in arrays]
    if missing:
        raise StoreError(
            f"stored {owner} lacks the array '{missing[0]}'; the file is damaged or foreign, "
            "re-create it"
        )
    found = int(np.asarray(arrays["format_version"]))
    if found != version:
        raise StoreError(
            f"stored {owner} has format version {found}, this gmctl reads version {version}; "
            "re-train it or upgrade gmctl"
        )
