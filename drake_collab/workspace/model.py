"""Where humans work in a cell: a Gaussian mixture over recorded hand positions.

The density p(x) = Σ_i π_i 𝒩(x | μ_i, Σ_i) is fitted with EM
(``sklearn.mixture.GaussianMixture``); the number of components can be chosen by
BIC. Positions are in metres; the model uses the floor coordinates (x, y) or all of
(x, y, z), as ``dims`` says.

What a fit needs, and refuses:

* at least :data:`MIN_POINTS_PER_COMPONENT_PER_DIMENSION` × d distinct points per
  component (20 for ``dims="xy"``, 30 for ``"xyz"``), and so at least that many
  overall: ``n_components="auto"`` tries only the counts the points can support,
  and an explicit count the points cannot support is an error. Fewer points
  per component fit EM's 1 mm "spikes" on single points, not a workspace.
* spread in every direction it models: all-identical points, or points on a
  line (or, for ``"xyz"``, on a plane, e.g. constant heights: use ``"xy"``)
  are refused (a spread below :data:`MIN_SPREAD` along some direction).
* a person's extents: a cloud that spreads more than 20 m or less than 1 cm
  along some coordinate warns with a
  :class:`~drake_collab.workspace.plausibility.PlausibilityWarning` (wrong units?);
  ``check_plausible=False`` says "I mean it".

scikit-learn's warnings (EM not converged, duplicate points) never leak out
bare: they are re-issued with what they mean for the fitted model.
"""

from __future__ import annotations

import json
import numbers
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from scipy.linalg import solve_triangular
from sklearn.base import BaseEstimator, DensityMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from sklearn.utils import check_array
from threadpoolctl import threadpool_limits

from drake_collab._files import atomic_write
from drake_collab.exceptions import DataFormatError, InvalidInputError, NotFittedError, shown
from drake_collab.workspace.plausibility import check_workspace_points

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "HumanWorkspaceModel",
    "MIN_POINTS_PER_COMPONENT_PER_DIMENSION",
    "MIN_SPREAD",
    "WEIGHT_SUM_TOLERANCE",
]

# A full covariance in d dimensions has d(d+3)/2 + 1 free parameters (6 in the
# plane, 10 in space); ten points per coordinate per component keep EM's
# estimate of each well determined and BIC from choosing one spike per point.
MIN_POINTS_PER_COMPONENT_PER_DIMENSION = 10
# Spread [m] below which a cloud is flat along some direction: no tracker is that quiet.
MIN_SPREAD = 1e-6
# |Σ π_i − 1| accepted in a loaded model (JSON written by hand keeps a few decimals).
WEIGHT_SUM_TOLERANCE = 1e-6
# Smallest covariance eigenvalue accepted [m²] (σ = 1 pm): keeps Σ⁻¹(μ − x) finite.
_MIN_EIGENVALUE = 1e-24
# Squared Mahalanobis distances and pulls are capped here, so that log p and its
# gradient stay finite for any finite query (only reached beyond ~1e150 σ).
_MAX_MAHALANOBIS2 = 1e300
_MAX_PULL = 1e300

_DIMS = {"xy": 2, "xyz": 3}
_COVARIANCE_TYPES = ("full", "tied", "diag", "spherical")
_FORMAT = "drake_collab.HumanWorkspaceModel"
_VERSION = 1
_FITTED = ("weights_", "means_", "covariances_", "n_components_", "bic_",
           "n_components_grid_", "n_features_in_", "converged_")  # fmt: skip
_PLAUSIBLE_HINT = "pass HumanWorkspaceModel(check_plausible=False) if they really are"


def _logsumexp(a: np.ndarray, axis: int, *, keepdims: bool = False) -> np.ndarray:
    """log Σ exp(a) along ``axis``, for finite ``a`` (scipy's costs 10× more per small call)."""
    top = np.max(a, axis=axis, keepdims=True)
    out = top + np.log(np.sum(np.exp(a - top), axis=axis, keepdims=True))
    return out if keepdims else np.squeeze(out, axis=axis)


def _full_covariances(gm: GaussianMixture, d: int) -> np.ndarray:
    """GaussianMixture.covariances_ of any covariance_type as full (K, d, d) matrices."""
    k, cov = gm.n_components, gm.covariances_
    if gm.covariance_type == "full":
        return np.array(cov, dtype=float)
    if gm.covariance_type == "tied":
        return np.repeat(cov[None, :, :], k, axis=0)
    if gm.covariance_type == "diag":
        return np.array([np.diag(c) for c in cov])
    return np.array([v * np.eye(d) for v in cov])  # spherical


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _mixture_problem(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> str | None:
    """What is wrong with a mixture's arrays (shapes already checked), or None."""
    for name, arr in (("weights_", weights), ("means_", means), ("covariances_", covariances)):
        if not np.all(np.isfinite(arr)):
            return f"{name} must be finite, got {arr.tolist()}"
    if np.any(weights <= 0.0):
        i = int(np.flatnonzero(weights <= 0.0)[0])
        return f"mixture weights must be positive; component {i} has weight {float(weights[i])!r}"
    total = float(np.sum(weights))
    if abs(total - 1.0) > WEIGHT_SUM_TOLERANCE:
        return (
            f"mixture weights must sum to 1 (within {WEIGHT_SUM_TOLERANCE:g}), "
            f"they sum to {shown(total)}"
        )
    for i, cov in enumerate(covariances):
        if np.max(np.abs(cov - cov.T)) > 1e-10 * max(float(np.max(np.abs(cov))), 1e-300):
            return f"covariance of component {i} is not symmetric: {cov.tolist()}"
        eigenvalues = np.linalg.eigvalsh(cov)
        if eigenvalues[0] < _MIN_EIGENVALUE:
            return (
                f"covariance of component {i} is not positive definite: eigenvalues "
                f"{eigenvalues.tolist()} [m²] (the smallest must be at least "
                f"{_MIN_EIGENVALUE:g} m²)"
            )
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            return f"covariance of component {i} has no Cholesky factor: {cov.tolist()}"
    return None


class HumanWorkspaceModel(DensityMixin, BaseEstimator):
    """Gaussian-mixture density of human hand positions in a cell [1/m², or 1/m³].

    Args:
        n_components: number of Gaussians, or "auto" to choose by BIC among
            1 … min(max_components, distinct points // (10·d)).
        covariance_type: as in GaussianMixture ("full", "tied", "diag", "spherical");
            the fitted ``covariances_`` are always full (K, d, d) matrices.
        dims: "xy" (floor coordinates) or "xyz"; inputs may carry (x, y) or (x, y, z)
            and the model takes the coordinates dims names.
        max_components: the largest count tried by "auto".
        random_state: seed for EM's initialisation (int, RandomState or None).
        n_init: EM restarts per count; reg_covar: added to covariance diagonals [m²].
        max_iter: EM iterations per restart (a fit that needs more warns, converged_ False).
        check_plausible: warn when the points do not spread like a person's hands
            in metres (1 cm … 20 m along each coordinate); False: "I mean it".

    Fitted attributes: ``weights_`` (K,), ``means_`` (K, d) [m], ``covariances_``
    (K, d, d) [m²], ``n_components_``, ``bic_`` (one value per count tried),
    ``n_components_grid_`` (the counts tried), ``converged_``, ``n_features_in_``.

    ``log_density`` and ``log_density_gradient`` are finite for every finite
    query (squared Mahalanobis distances are capped at 1e300, far beyond any
    position in a cell); a non-finite query raises.
    """

    def __init__(
        self,
        n_components: int | str = "auto",
        covariance_type: str = "full",
        dims: str = "xy",
        max_components: int = 8,
        random_state: int | np.random.RandomState | None = None,
        n_init: int = 1,
        reg_covar: float = 1e-6,
        max_iter: int = 100,
        check_plausible: bool = True,
    ) -> None:
        self.n_components = n_components
        self.covariance_type = covariance_type
        self.dims = dims
        self.max_components = max_components
        self.random_state = random_state
        self.n_init = n_init
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.check_plausible = check_plausible

    # -- input handling -----------------------------------------------------------------------

    def _check_params(self) -> None:
        if self.dims not in _DIMS:
            raise InvalidInputError(f"dims must be 'xy' or 'xyz', got {self.dims!r}")
        if self.covariance_type not in _COVARIANCE_TYPES:
            raise InvalidInputError(
                f"covariance_type must be one of {_COVARIANCE_TYPES}, got {self.covariance_type!r}"
            )
        if isinstance(self.n_components, str):
            if self.n_components != "auto":
                raise InvalidInputError(
                    f"n_components must be 'auto' or a positive int, got {self.n_components!r}"
                )
            if not _is_int(self.max_components) or self.max_components < 1:
                raise InvalidInputError(
                    f"max_components must be a positive int, got {self.max_components!r}"
                )
        elif not _is_int(self.n_components) or self.n_components < 1:
            raise InvalidInputError(
                f"n_components must be 'auto' or a positive int, got {self.n_components!r}"
            )
        for name in ("n_init", "max_iter"):
            value = getattr(self, name)
            if not _is_int(value) or value < 1:
                raise InvalidInputError(f"{name} must be a positive int, got {shown(value)}")
        if not (
            isinstance(self.reg_covar, numbers.Real)
            and not isinstance(self.reg_covar, bool)
            and np.isfinite(self.reg_covar)
            and self.reg_covar >= 0.0
        ):
            raise InvalidInputError(
                f"reg_covar must be a finite number >= 0 [m²], got {shown(self.reg_covar)}"
            )
        if not (
            self.random_state is None
            or (_is_int(self.random_state) and 0 <= self.random_state < 2**32)
            or isinstance(self.random_state, np.random.RandomState)
        ):
            raise InvalidInputError(
                f"random_state must be None, an int in [0, 2**32) or a numpy RandomState, "
                f"got {self.random_state!r}"
            )
        if not isinstance(self.check_plausible, bool | np.bool_):
            raise InvalidInputError(
                f"check_plausible must be True or False, got {self.check_plausible!r}"
            )

    def _validated(self, X: npt.ArrayLike, *, fitting: bool) -> np.ndarray:
        """X as a finite (M, 2|3) float array, checked against dims (all its columns)."""
        d = _DIMS[self.dims]
        if (
            not fitting
            and isinstance(X, np.ndarray)
            and X.dtype == np.float64
            and X.ndim in (1, 2)
            and X.size
            and np.isfinite(X).all()
        ):
            # A query the search makes at every evaluation: already what check_array
            # would return (which costs 10× the density itself).
            arr = X
        else:
            try:
                arr = check_array(X, dtype=np.float64, ensure_2d=fitting, input_name="X")
            except (ValueError, TypeError) as e:
                raise InvalidInputError(str(e)) from None
        if arr.ndim == 1:  # one point (x, y) or (x, y, z)
            arr = arr[None, :]
        if fitting and len(arr) < 2:
            raise InvalidInputError(
                f"n_samples = {len(arr)}: at least 2 points are needed to fit a Gaussian"
            )
        width = arr.shape[1]
        if width < d or width > 3:
            expected = "2 or 3" if d == 2 else "3"
            raise InvalidInputError(
                f"X has n_features = {width}, but dims={self.dims!r} expects {expected} "
                "coordinates (x, y[, z]) per point"
            )
        return arr

    def _points(self, X: npt.ArrayLike, *, fitting: bool) -> np.ndarray:
        """Validate X and return the (M, d) coordinates named by dims."""
        return self._validated(X, fitting=fitting)[:, : _DIMS[self.dims]]

    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise NotFittedError(
                "This HumanWorkspaceModel is not fitted yet; call fit(points) first."
            )

    def _check_spread(self, P: np.ndarray) -> np.ndarray:
        """Refuse a cloud flat along some direction; return its principal spreads [m]."""
        n, d = P.shape
        centred = P - P.mean(axis=0)
        _, singular, directions = np.linalg.svd(centred, full_matrices=False)
        sigma = singular / np.sqrt(n)  # principal standard deviations [m]
        coords = "(x, y)" if d == 2 else "(x, y, z)"
        if np.all(P == P[0]):
            raise InvalidInputError(
                f"all {n} points are identical ({coords} = {P[0].tolist()} m): a density "
                "of where people work needs hand positions that spread"
            )
        flat_limit = max(MIN_SPREAD, 1e-9 * sigma[0])
        if sigma[-1] <= flat_limit:
            flat_direction = directions[-1] * np.sign(
                directions[-1][np.argmax(np.abs(directions[-1]))]
            )
            flat = (np.round(flat_direction, 3) + 0.0).tolist()  # + 0.0: no "-0.0"
            shape = "a line" if d == 2 or sigma[-2] <= flat_limit else "a plane"
            advice = " (constant heights? use dims='xy')" if d == 3 and shape == "a plane" else ""
            raise InvalidInputError(
                f"the {n} points lie on {shape}{advice}: their spread along the direction "
                f"{flat} of {coords} is {sigma[-1]:.3g} m (at most {flat_limit:.3g} m); a "
                f"Gaussian density needs spread in every direction of dims={self.dims!r}"
            )
        return sigma

    # -- learning -----------------------------------------------------------------------------

    def fit(self, X: npt.ArrayLike, y: object = None) -> HumanWorkspaceModel:
        """Fit the mixture to hand positions X (N, 2) or (N, 3) [m] by EM; return self.

        Raises InvalidInputError for too few distinct points (fewer than
        10·d per component), a degenerate cloud, or an EM that breaks down;
        warns for a cloud of implausible extent (see the module docstring).
        """
        self._check_params()
        arr = self._validated(X, fitting=True)
        d = _DIMS[self.dims]
        P = arr[:, :d]
        n = len(P)
        sigma = self._check_spread(P)
        if self.check_plausible:
            check_workspace_points(P, hint=_PLAUSIBLE_HINT)
        distinct = len(np.unique(P, axis=0))
        per_component = MIN_POINTS_PER_COMPONENT_PER_DIMENSION * d
        counted = f"{n} points" if distinct == n else f"{n} points ({distinct} distinct)"
        if self.n_components == "auto":
            largest = min(int(self.max_components), distinct // per_component)
            if largest < 1:
                raise InvalidInputError(
                    f"{counted}: a model with dims={self.dims!r} needs at least "
                    f"{per_component} distinct points per component "
                    f"({MIN_POINTS_PER_COMPONENT_PER_DIMENSION} per coordinate)"
                )
            grid = list(range(1, largest + 1))
        else:
            k = int(self.n_components)
            if distinct < k * per_component:
                raise InvalidInputError(
                    f"n_components={k} needs at least {k * per_component} distinct points "
                    f"({per_component} per component for dims={self.dims!r}), got {counted}"
                )
            grid = [k]
        models, bic, caught = [], [], []
        # EM on 2-3 coordinates is all tiny matrix products: BLAS threads only
        # contend (measured 5.4 s with them vs 0.1 s without on a loaded machine).
        with threadpool_limits(limits=1):
            for k in grid:
                with warnings.catch_warnings(record=True) as raised:
                    warnings.simplefilter("always")
                    try:
                        gm = GaussianMixture(
                            n_components=k,
                            covariance_type=self.covariance_type,
                            reg_covar=self.reg_covar,
                            n_init=self.n_init,
                            max_iter=self.max_iter,
                            random_state=self.random_state,
                        ).fit(P)
                    except ValueError as e:  # sklearn: "ill-defined empirical covariance"
                        spreads = ", ".join(f"{s:.3g}" for s in sigma)
                        raise InvalidInputError(
                            f"EM failed with {k} components on {counted}: a component's "
                            f"covariance became singular ({e}). The points' principal spreads "
                            f"are [{spreads}] m; check their units, or raise reg_covar "
                            f"(now {self.reg_covar:g} m²)"
                        ) from None
                models.append(gm)
                bic.append(gm.bic(P))
                caught.append(raised)
        best = int(np.argmin(bic))
        gm = models[best]
        self._reissue(caught[best], int(grid[best]))
        weights = np.array(gm.weights_, dtype=float)
        means = np.array(gm.means_, dtype=float)
        covariances = _full_covariances(gm, d)
        problem = _mixture_problem(weights, means, covariances)
        if problem is not None:
            raise InvalidInputError(f"EM returned an unusable mixture on {counted}: {problem}")
        self.weights_ = weights
        self.means_ = means
        self.covariances_ = covariances
        self.n_components_ = int(grid[best])
        self.bic_ = np.array(bic, dtype=float)
        self.n_components_grid_ = np.array(grid, dtype=int)
        self.converged_ = bool(gm.converged_)
        self.n_features_in_ = int(arr.shape[1])
        return self

    @staticmethod
    def _reissue(raised: list[warnings.WarningMessage], k: int) -> None:
        """Re-issue scikit-learn's warnings about the chosen fit with what they mean."""
        seen = set()
        for record in raised:
            text = str(record.message)
            if (record.category, text) in seen:
                continue
            seen.add((record.category, text))
            if "distinct clusters" in text:
                meaning = (
                    "the points hold many duplicates (a marker held while occluded?); "
                    "the mixture may put components on them: drop the duplicates"
                )
            elif issubclass(record.category, ConvergenceWarning):
                meaning = (
                    "EM stopped before converging, the mixture is its last iterate "
                    "(converged_ is False): raise max_iter or n_init, or give more points"
                )
            else:
                meaning = "from scikit-learn's GaussianMixture"
            warnings.warn(
                f"HumanWorkspaceModel.fit with {k} components: {meaning} [scikit-learn: {text}]",
                record.category,
                stacklevel=3,
            )

    # -- density ------------------------------------------------------------------------------

    def _component_terms(
        self, P: np.ndarray, *, with_pulls: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """log(π_i 𝒩(p | μ_i, Σ_i)) (M, K) and the pulls Σ_i⁻¹(μ_i − p) (K, M, d) [1/m].

        Both finite for every finite p: rows where the direct formula overflows
        (queries ~1e150 σ away) are recomputed by :meth:`_far_terms`.
        """
        d = P.shape[1]
        inverse, log_det = self._factors()
        with np.errstate(over="ignore", invalid="ignore"):
            # z = L_i⁻¹ (p − μ_i) for every component and query at once (K, M, d): the
            # search evaluates one query at a time, where per-component calls cost 10×.
            z = np.einsum("kij,kmj->kmi", inverse, P[None, :, :] - self.means_[:, None, :])
            log_terms = (
                np.log(self.weights_)[:, None]
                - 0.5 * (d * np.log(2.0 * np.pi) + log_det[:, None] + np.sum(z * z, axis=2))
            ).T
            # Σ_i⁻¹ (μ_i − p) = −L_i⁻ᵀ z.
            pulls = -np.einsum("kji,kmj->kmi", inverse, z) if with_pulls else None
        far = ~np.all(np.isfinite(log_terms), axis=1)
        if pulls is not None:
            far |= ~np.all(np.isfinite(pulls), axis=(0, 2))
        if far.any():
            far_logs, far_pulls = self._far_terms(P[far])
            log_terms[far] = far_logs
            if pulls is not None:
                pulls[:, far] = far_pulls
        return log_terms, pulls

    def _factors(self) -> tuple[np.ndarray, np.ndarray]:
        """L_i⁻¹ (K, d, d) [1/m] and log det Σ_i (K,) of the fitted covariances Σ_i = L_i L_iᵀ.

        Computed once for each fit (or load): kept with the covariances they belong to.
        """
        covariances = self.covariances_
        cached = self.__dict__.get("_factors_of")
        if cached is not None and cached[0] is covariances:
            return cached[1], cached[2]
        factors = np.linalg.cholesky(covariances)
        eye = np.eye(covariances.shape[1])
        inverse = np.stack(
            [solve_triangular(L, eye, lower=True, check_finite=False) for L in factors]
        )
        log_det = 2.0 * np.sum(np.log(np.diagonal(factors, axis1=1, axis2=2)), axis=1)
        self._factors_of = (covariances, inverse, log_det)
        return inverse, log_det

    def _far_terms(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_component_terms` for far queries: scaled so nothing overflows, then capped."""
        m, d = P.shape
        k = len(self.weights_)
        scale = np.maximum(np.max(np.abs(P), axis=1), max(1.0, float(np.max(np.abs(self.means_)))))
        log_terms = np.empty((m, k))
        pulls = np.empty((k, m, d))
        with np.errstate(over="ignore", divide="ignore"):
            for i, (w, mu, cov) in enumerate(zip(self.weights_, self.means_,
                                                 self.covariances_, strict=True)):  # fmt: skip
                L = np.linalg.cholesky(cov)
                diff = P / scale[:, None] - mu / scale[:, None]  # |diff| <= 2: no overflow
                z = solve_triangular(L, diff.T, lower=True, check_finite=False)
                log_mahalanobis2 = 2.0 * np.log(scale) + np.log(np.sum(z * z, axis=0))
                mahalanobis2 = np.exp(np.minimum(log_mahalanobis2, np.log(_MAX_MAHALANOBIS2)))
                log_det = 2.0 * np.sum(np.log(np.diag(L)))
                log_terms[:, i] = np.log(w) - 0.5 * (
                    d * np.log(2.0 * np.pi) + log_det + mahalanobis2
                )
                pull = -solve_triangular(L.T, z, lower=False, check_finite=False).T
                pulls[i] = np.clip(pull * scale[:, None], -_MAX_PULL, _MAX_PULL)
        return log_terms, pulls

    def score_samples(self, X: npt.ArrayLike) -> np.ndarray:
        """Log density log p(x) for each point of X (M, 2|3) [m] or one point (2|3,); (M,)."""
        self._check_fitted()
        log_terms, _ = self._component_terms(self._points(X, fitting=False), with_pulls=False)
        return _logsumexp(log_terms, axis=1)

    def log_density(self, x: npt.ArrayLike) -> np.ndarray:
        """log p(x) for x (M, 2|3) [m] or one point (2|3,); shape (M,) ((1,) for one point)."""
        return self.score_samples(x)

    def log_density_gradient(self, x: npt.ArrayLike) -> np.ndarray:
        """∇ log p(x) [1/m] for x (M, 2|3) [m] or one point; shape (M, width of x).

        Σ_i r_i(x) Σ_i⁻¹ (μ_i − x), r_i the responsibilities; the coordinates that
        ``dims`` does not use (z for "xy") get 0.
        """
        self._check_fitted()
        X = self._validated(x, fitting=False)
        P = X[:, : _DIMS[self.dims]]
        log_terms, pulls = self._component_terms(P, with_pulls=True)
        assert pulls is not None
        r = np.exp(log_terms - _logsumexp(log_terms, axis=1, keepdims=True))
        # Far queries' capped log terms can be equal to the last bit, so that
        # logsumexp loses its log K: renormalise those rows (the others sum to 1).
        total = r.sum(axis=1, keepdims=True)
        r = np.where(np.abs(total - 1.0) > 1e-9, r / total, r)
        grad = np.zeros(X.shape)
        grad[:, : P.shape[1]] = np.einsum("mi,imd->md", r, pulls)
        return grad

    def density(self, x: npt.ArrayLike) -> np.ndarray:
        """p(x) = Σ π_i 𝒩(x | μ_i, Σ_i) for x (M, 2|3) [m] or one point; shape (M,) [1/m^d]."""
        return np.exp(self.score_samples(x))

    def mahalanobis(self, x: npt.ArrayLike) -> np.ndarray:
        """Distance [σ] from x (M, 2|3) [m] to the nearest component: min_i ‖L_i⁻¹(x − μ_i)‖.

        "Where humans work" is inside the 2σ ellipse of some component
        (distance ≤ 2); shape (M,) ((1,) for one point).
        """
        return self.mahalanobis_with_gradient(x)[0]

    def mahalanobis_with_gradient(self, x: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`mahalanobis` (M,) and its gradient (M, width of x) [σ/m].

        The gradient is the nearest component's Σ⁻¹(x − μ)/d (0 at the mean);
        the coordinates that ``dims`` does not use get 0.
        """
        self._check_fitted()
        X = self._validated(x, fitting=False)
        P = X[:, : _DIMS[self.dims]]
        best = np.full(len(P), np.inf)
        grad = np.zeros(X.shape)
        for mu, cov in zip(self.means_, self.covariances_, strict=True):
            L = np.linalg.cholesky(cov)
            z = solve_triangular(L, (P - mu).T, lower=True, check_finite=False)
            d = np.sqrt(np.sum(z * z, axis=0))
            nearer = d < best
            if nearer.any():
                best[nearer] = d[nearer]
                pull = solve_triangular(L.T, z, lower=False, check_finite=False).T
                with np.errstate(invalid="ignore", divide="ignore"):
                    g = np.where(d[:, None] > 0, pull / d[:, None], 0.0)
                grad[nearer, : P.shape[1]] = g[nearer]
        return best, grad

    def score(self, X: npt.ArrayLike, y: object = None) -> float:
        """Mean log density of X (M, 2|3) [m]."""
        return float(np.mean(self.score_samples(X)))

    # -- persistence --------------------------------------------------------------------------

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the parameters and fitted values as JSON (exact float round trip).

        Refuses to replace an existing file unless ``overwrite``; written atomically.
        """
        self._check_fitted()
        params = {
            k: (v.item() if isinstance(v, np.generic) else v)  # numpy scalars → JSON numbers
            for k, v in self.get_params(deep=False).items()
        }
        if not (params["random_state"] is None or isinstance(params["random_state"], int)):
            # A RandomState object has no JSON form; it only matters for refitting.
            params["random_state"] = None
        doc = {
            "format": _FORMAT,
            "version": _VERSION,
            "params": params,
            "fitted": {
                "weights_": self.weights_.tolist(),
                "means_": self.means_.tolist(),
                "covariances_": self.covariances_.tolist(),
                "n_components_": self.n_components_,
                "bic_": self.bic_.tolist(),
                "n_components_grid_": self.n_components_grid_.tolist(),
                "n_features_in_": self.n_features_in_,
                "converged_": self.converged_,
            },
        }
        text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
        return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"),
                            overwrite=overwrite)  # fmt: skip

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> HumanWorkspaceModel:
        """Read a model written by :meth:`save`, checking every value.

        Raises DataFormatError naming the file and what is wrong: not JSON, not
        an object, missing or unknown keys, wrong shapes, non-finite values,
        mixture weights that are not positive or do not sum to 1, covariances
        that are not symmetric positive definite. A missing file raises
        FileNotFoundError.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise
        except (OSError, UnicodeDecodeError) as e:
            raise DataFormatError(f"not a readable UTF-8 text file ({e})", path=path) from None
        if not text.strip():
            raise DataFormatError(f"the file is empty; expected a saved {cls.__name__}", path=path)
        try:
            doc = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as e:
            raise DataFormatError(f"not a JSON file ({e})", path=path) from None
        if not isinstance(doc, dict):
            raise DataFormatError(
                f"expected a JSON object (a saved {cls.__name__}), got a {type(doc).__name__}",
                path=path,
            )
        if doc.get("format") != _FORMAT:
            raise DataFormatError(f"not a saved {cls.__name__} (no format {_FORMAT!r})", path=path)
        if doc.get("version") != _VERSION:
            raise DataFormatError(
                f"unsupported version {doc.get('version')!r} (this drake_collab reads {_VERSION})",
                path=path,
            )
        for key in ("params", "fitted"):
            if not isinstance(doc.get(key), dict):
                raise DataFormatError(
                    f"{key!r} must be a JSON object, got {type(doc.get(key)).__name__}", path=path
                )
        params, fitted = doc["params"], doc["fitted"]
        unknown = sorted(set(params) - set(cls._get_param_names()))
        if unknown:
            raise DataFormatError(f"unknown params {unknown}", path=path)
        model = cls(**params)
        try:
            model._check_params()
        except InvalidInputError as e:
            raise DataFormatError(f"bad params: {e}", path=path) from None
        missing = [k for k in _FITTED if k not in fitted]
        if missing:
            raise DataFormatError(f"missing fitted values {missing}", path=path)
        model._set_fitted(fitted, path)
        return model

    def _set_fitted(self, fitted: dict[str, Any], path: Path) -> None:
        """Check the loaded fitted values of a model with valid params and set them."""
        d = _DIMS[self.dims]

        def integer(key: str, *, low: int) -> int:
            value = fitted[key]
            if not _is_int(value) or value < low:
                raise DataFormatError(
                    f"{key} must be an int >= {low}, got {shown(value)}", path=path
                )
            return int(value)

        def array(key: str, shape: tuple[int, ...], meaning: str) -> np.ndarray:
            """fitted[key] as a float array of ``shape`` (-1: any length)."""
            try:
                arr = np.array(fitted[key], dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise DataFormatError(
                    f"{key} must be a numeric array ({meaning}), got {str(fitted[key])[:80]}",
                    path=path,
                ) from None
            if arr.ndim != len(shape) or any(
                want not in (-1, got) for want, got in zip(shape, arr.shape, strict=True)
            ):
                raise DataFormatError(
                    f"{key} must have shape {shape} ({meaning}), got {arr.shape}", path=path
                )
            return arr

        k = integer("n_components_", low=1)
        if _is_int(self.n_components) and k != self.n_components:
            raise DataFormatError(
                f"n_components_ = {k} but params say n_components = {self.n_components}",
                path=path,
            )
        mixture = f"{k} components in {d} dimensions for dims={self.dims!r}"
        weights = array("weights_", (k,), mixture)
        means = array("means_", (k, d), mixture)
        covariances = array("covariances_", (k, d, d), mixture)
        problem = _mixture_problem(weights, means, covariances)
        if problem is not None:
            raise DataFormatError(problem, path=path)
        grid = array("n_components_grid_", (-1,), "the counts tried")
        if (
            len(grid) == 0
            or not np.all(np.isfinite(grid) & (grid == np.round(grid)) & (grid >= 1))
            or k not in grid
        ):
            raise DataFormatError(
                f"n_components_grid_ must be the positive counts tried, including "
                f"n_components_ = {k}; got {grid.tolist()}",
                path=path,
            )
        bic = array("bic_", grid.shape, "one value per count tried")
        if not np.all(np.isfinite(bic)):
            raise DataFormatError(f"bic_ must be finite, got {bic.tolist()}", path=path)
        n_features = integer("n_features_in_", low=d)
        if n_features > 3:
            raise DataFormatError(f"n_features_in_ must be {d} or 3, got {n_features}", path=path)
        if not isinstance(fitted["converged_"], bool):
            raise DataFormatError(
                f"converged_ must be true or false, got {fitted['converged_']!r}", path=path
            )
        self.weights_ = weights
        self.means_ = means
        self.covariances_ = covariances
        self.n_components_ = k
        self.bic_ = bic
        self.n_components_grid_ = grid.astype(int)
        self.n_features_in_ = n_features
        self.converged_ = fitted["converged_"]

    # -- plotting -----------------------------------------------------------------------------

    def plot(
        self,
        ax: Axes,
        points: npt.ArrayLike | None = None,
        *,
        n_std: tuple[float, ...] = (1.0, 2.0),
        color: str = "C0",
        point_color: str = "0.6",
    ) -> Axes:
        """Draw the points and each component's n_std-σ ellipses (x, y marginal) on ``ax``.

        Args:
            ax: a matplotlib Axes (nothing is shown; the caller owns the figure).
            points: optional (N, 2|3) points [m] to scatter underneath.
            n_std: the σ levels of the ellipses (dimensionless).
            color, point_color: matplotlib colours of the ellipses and the points.
        Returns ``ax``.
        """
        from matplotlib.patches import Ellipse

        self._check_fitted()
        if points is not None:
            P = self._points(points, fitting=False)
            ax.scatter(P[:, 0], P[:, 1], s=2, color=point_color, label="hand positions")
        for w, mu, cov in zip(self.weights_, self.means_, self.covariances_, strict=True):
            vals, vecs = np.linalg.eigh(cov[:2, :2])
            angle = np.degrees(np.arctan2(vecs[1, -1], vecs[0, -1]))
            for k, level in enumerate(n_std):
                ax.add_patch(
                    Ellipse(
                        mu[:2],
                        2.0 * level * np.sqrt(vals[-1]),
                        2.0 * level * np.sqrt(vals[0]),
                        angle=angle,
                        fill=False,
                        color=color,
                        alpha=float(np.clip(0.4 + w, 0.4, 1.0)),
                        linestyle="-" if k == 0 else "--",
                    )
                )
            ax.plot(mu[0], mu[1], "+", color=color)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        return ax
