"""The baseline reachability heuristic of the HFTS planner (ref. [14] of the paper).

Stored hand configurations are indexed by the grasp code of their fingertips. Each code
dimension is min-max normalised with the range of the training codes, and the three
distance dimensions (the first three of the code, Eq. 1) are multiplied by
``distance_weight`` (x5 for the SDH in ref. [14]) so that fingertip distances count more
than normal differences. A query returns the configuration of the nearest stored code and
``reach = -distance`` (larger is more reachable, as for the forest).
"""

from __future__ import annotations

import numbers
from typing import Mapping

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from gmctl.errors import InputError
from gmctl.heuristic.base import Heuristic, check_inputs, check_training_data, require_arrays

#: How many leading code dimensions are fingertip distances (Eq. 1: |p1-p2|, |p2-p3|, |p3-p1|).
N_DISTANCE_DIMS = 3


class KdTreeHeuristic(Heuristic):
    """Nearest stored grasp code, in a weighted min-max normalised code space.

    Parameters
    ----------
    distance_weight : float
        Factor on the (normalised) distance dimensions of the code.

    Attributes
    ----------
    codes_ : numpy.ndarray, shape (N, p)
        The training codes as given.
    joints_ : numpy.ndarray, shape (N, d)
        The configuration of each stored code.
    code_min_, code_range_ : numpy.ndarray, shape (p,)
        Per-dimension minimum and range of the training codes (a zero range is taken as 1).
    scale_ : numpy.ndarray, shape (p,)
        ``weight / range`` per dimension: a code c maps to ``(c - code_min_) * scale_``.
    tree_ : scipy.spatial.cKDTree
        Over the normalised, weighted codes (rebuilt on load, never stored).

    Examples
    --------
    >>> baseline = KdTreeHeuristic().fit(codes, joints)   # (N, 6), (N, 7)
    >>> theta, reach = baseline.predict(query_codes)      # reach = -distance
    """

    def __init__(self, distance_weight: float = 5.0):
        self.distance_weight = distance_weight

    def fit(self, X: npt.ArrayLike, Y: npt.ArrayLike) -> "KdTreeHeuristic":
        """Store the codes ``X (N, p)`` and configurations ``Y (N, d)`` and build the tree.

        Returns
        -------
        self

        Raises
        ------
        InputError
            On malformed data or a non-positive ``distance_weight``.
        InsufficientDataError
            Without any sample.
        """
        X, Y = check_training_data(X, Y, min_samples=1)
        weight = self.distance_weight
        if not isinstance(weight, numbers.Real) or not np.isfinite(float(weight)) or weight <= 0:
            raise InputError(f"distance_weight must be a positive number, got {weight!r}")
        code_min = X.min(axis=0)
        code_range = X.max(axis=0) - code_min
        self._build(X, Y, code_min, code_range)
        return self

    def _build(self, codes: np.ndarray, joints: np.ndarray, code_min: np.ndarray, code_range: np.ndarray) -> None:
        code_range = np.where(code_range > 0, code_range, 1.0)
        weights = np.ones(codes.shape[1])
        weights[:N_DISTANCE_DIMS] = float(self.distance_weight)
        self.codes_ = codes
        self.joints_ = joints
        self.code_min_ = code_min
        self.code_range_ = code_range
        self.scale_ = weights / code_range
        self.tree_ = cKDTree((codes - code_min) * self.scale_, balanced_tree=False,
                             compact_nodes=False)
        self.n_features_in_ = int(codes.shape[1])
        self.n_outputs_ = int(joints.shape[1])

    def predict(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Configuration of the nearest stored code, and minus the distance to it.

        Parameters
        ----------
        X : array_like, shape (M, p)
            Query codes (raw; normalised here with the training range).

        Returns
        -------
        theta : numpy.ndarray, shape (M, d)
            The stored joints of the nearest code (exactly, no interpolation).
        reach : numpy.ndarray, shape (M,)
            ``-distance`` in the weighted normalised code space (0 for a stored code).
        """
        self._check_is_fitted()
        X = check_inputs(X, self.n_features_in_)
        distance, index = self.tree_.query((X - self.code_min_) * self.scale_, k=1)
        return self.joints_[index], -distance

    def to_arrays(self) -> dict[str, np.ndarray]:
        """``codes``, ``joints``, ``code_min``, ``code_range``, ``distance_weight``,
        ``format_version``; the tree is rebuilt from them on load."""
        self._check_is_fitted()
        return {
            "codes": self.codes_,
            "joints": self.joints_,
            "code_min": self.code_min_,
            "code_range": self.code_range_,
            "distance_weight": np.array(float(self.distance_weight)),
            "format_version": np.array(self.FORMAT_VERSION),
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "KdTreeHeuristic":
        """Rebuild the heuristic (and its kd-tree) from :meth:`to_arrays` output.

        Raises
        ------
        StoreError
            If arrays are missing or of another format version.
        """
        require_arrays(arrays, ("codes", "joints", "code_min", "code_range", "distance_weight",
                                "format_version"), "kd-tree heuristic", cls.FORMAT_VERSION)
        model = cls(distance_weight=float(np.asarray(arrays["distance_weight"])))
        model._build(np.asarray(arrays["codes"], dtype=np.float64),
                     np.asarray(arrays["joints"], dtype=np.float64),
                     np.asarray(arrays["code_min"], dtype=np.float64),
                     np.asarray(arrays["code_range"], dtype=np.float64))
        return model
