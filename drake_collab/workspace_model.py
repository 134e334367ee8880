"""Where humans work in a cell: a Gaussian mixture over recorded hand positions.

The density p(x) = Σ_i π_i 𝒩(x | μ_i, Σ_i) is fitted with EM
(``sklearn.mixture.GaussianMixture``); the number of components can be chosen by
BIC. Positions are in metres; the model uses the floor coordinates (x, y) or all of
(x, y, z), as ``dims`` says.
"""

from __future__ import annotations

import json
import numbers
from pathlib import Path

import numpy as np
from scipy.linalg import solve_triangular
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, DensityMixin
from sklearn.mixture import GaussianMixture
from sklearn.utils import check_array
from threadpoolctl import threadpool_limits

from drake_collab.exceptions import DataFormatError, InvalidInputError, NotFittedError

__all__ = ["HumanWorkspaceModel"]

_DIMS = {"xy": 2, "xyz": 3}
_COVARIANCE_TYPES = ("full", "tied", "diag", "spherical")
_FORMAT = "drake_collab.HumanWorkspaceModel"
_FITTED = ("weights_", "means_", "covariances_", "n_components_", "bic_",
           "n_components_grid_", "n_features_in_", "converged_")  # fmt: skip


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


class HumanWorkspaceModel(DensityMixin, BaseEstimator):
    """Gaussian-mixture density of human hand positions in a cell [1/m², or 1/m³].

    Args:
        n_components: number of Gaussians, or "auto" to choose 1…max_components by BIC.
        covariance_type: as in GaussianMixture ("full", "tied", "diag", "spherical");
            the fitted ``covariances_`` are always full (K, d, d) matrices.
        dims: "xy" (floor coordinates) or "xyz"; inputs may carry (x, y) or (x, y, z)
            and the model takes the coordinates dims names.
        max_components: the largest count tried by "auto".
        random_state: seed for EM's initialisation (int, RandomState or None).
        n_init: EM restarts per count; reg_covar: added to covariance diagonals [m²].

    Fitted attributes: ``weights_`` (K,), ``means_`` (K, d) [m], ``covariances_``
    (K, d, d) [m²], ``n_components_``, ``bic_`` (one value per count tried),
    ``n_components_grid_`` (the counts tried), ``converged_``, ``n_features_in_``.
    """

    def __init__(
        self,
        n_components="auto",
        covariance_type="full",
        dims="xy",
        max_components=8,
        random_state=None,
        n_init=1,
        reg_covar=1e-6,
    ):
        self.n_components = n_components
        self.covariance_type = covariance_type
        self.dims = dims
        self.max_components = max_components
        self.random_state = random_state
        self.n_init = n_init
        self.reg_covar = reg_covar

    # -- input handling -----------------------------------------------------------------------

    def _check_params(self):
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
            if not isinstance(self.max_components, numbers.Integral) or self.max_components < 1:
                raise InvalidInputError(
                    f"max_components must be a positive int, got {self.max_components!r}"
                )
        elif not isinstance(self.n_components, numbers.Integral) or self.n_components < 1:
            raise InvalidInputError(
                f"n_components must be 'auto' or a positive int, got {self.n_components!r}"
            )

    def _points(self, X, *, fitting: bool) -> np.ndarray:
        """Validate X and return the (M, d) coordinates named by dims."""
        d = _DIMS[self.dims]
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
        return arr[:, :d]

    def _check_fitted(self):
        if not hasattr(self, "weights_"):
            raise NotFittedError(
                "This HumanWorkspaceModel is not fitted yet; call fit(points) first."
            )

    # -- learning -----------------------------------------------------------------------------

    def fit(self, X, y=None):
        """Fit the mixture to hand positions X (N, 2) or (N, 3) [m] by EM; return self."""
        self._check_params()
        P = self._points(X, fitting=True)
        n, d = P.shape
        if self.n_components == "auto":
            grid = list(range(1, min(int(self.max_components), n) + 1))
        else:
            if n < self.n_components:
                raise InvalidInputError(
                    f"fewer points ({n}) than components ({self.n_components})"
                )
            grid = [int(self.n_components)]
        models, bic = [], []
        # EM on 2-3 coordinates is all tiny matrix products: BLAS threads only
        # contend (measured 5.4 s with them vs 0.1 s without on a loaded machine).
        with threadpool_limits(limits=1):
            for k in grid:
                gm = GaussianMixture(
                    n_components=k,
                    covariance_type=self.covariance_type,
                    reg_covar=self.reg_covar,
                    n_init=self.n_init,
                    random_state=self.random_state,
                ).fit(P)
                models.append(gm)
                bic.append(gm.bic(P))
        best = int(np.argmin(bic))
        gm = models[best]
        self.weights_ = np.array(gm.weights_, dtype=float)
        self.means_ = np.array(gm.means_, dtype=float)
        self.covariances_ = _full_covariances(gm, d)
        self.n_components_ = int(grid[best])
        self.bic_ = np.array(bic, dtype=float)
        self.n_components_grid_ = np.array(grid, dtype=int)
        self.converged_ = bool(gm.converged_)
        self.n_features_in_ = int(np.shape(X)[1])
        return self

    # -- density ------------------------------------------------------------------------------

    def score_samples(self, X) -> np.ndarray:
        """Log density log p(x) for each point of X (M, 2|3) or one point (2|3,); shape (M,)."""
        self._check_fitted()
        P = self._points(X, fitting=False)
        d = P.shape[1]
        log_terms = np.empty((len(P), len(self.weights_)))
        for i, (w, mu, cov) in enumerate(zip(self.weights_, self.means_, self.covariances_,
                                             strict=True)):  # fmt: skip
            L = np.linalg.cholesky(cov)
            z = solve_triangular(L, (P - mu).T, lower=True)
            log_det = 2.0 * np.sum(np.log(np.diag(L)))
            log_terms[:, i] = (
                np.log(w) - 0.5 * (d * np.log(2.0 * np.pi) + log_det + np.sum(z * z, axis=0))
            )
        return logsumexp(log_terms, axis=1)

    def log_density(self, x) -> np.ndarray:
        """log p(x) for x (M, 2|3) or one point (2|3,); shape (M,) ((1,) for one point)."""
        return self.score_samples(x)

    def log_density_gradient(self, x) -> np.ndarray:
        """∇ log p(x) [1/m] for x (M, 2|3) or one point; shape (M, width of x).

        Σ_i r_i(x) Σ_i⁻¹ (μ_i − x), r_i the responsibilities; the coordinates that
        ``dims`` does not use (z for "xy") get 0.
        """
        self._check_fitted()
        X = np.atleast_2d(np.asarray(x, dtype=float))
        P = self._points(X, fitting=False)
        log_terms = np.empty((len(P), len(self.weights_)))
        pulls = np.empty((len(self.weights_),) + P.shape)
        for i, (w, mu, cov) in enumerate(zip(self.weights_, self.means_, self.covariances_,
                                             strict=True)):  # fmt: skip
            L = np.linalg.cholesky(cov)
            z = solve_triangular(L, (P - mu).T, lower=True)
            log_det = 2.0 * np.sum(np.log(np.diag(L)))
            log_terms[:, i] = np.log(w) - 0.5 * (
                P.shape[1] * np.log(2.0 * np.pi) + log_det + np.sum(z * z, axis=0)
            )
            pulls[i] = -solve_triangular(L.T, z, lower=False).T
        r = np.exp(log_terms - logsumexp(log_terms, axis=1, keepdims=True))
        grad = np.zeros(X.shape)
        grad[:, : P.shape[1]] = np.einsum("mi,imd->md", r, pulls)
        return grad

    def density(self, x) -> np.ndarray:
        """p(x) = Σ π_i 𝒩(x | μ_i, Σ_i) for x (M, 2|3) or one point; shape (M,) [1/m^d]."""
        return np.exp(self.score_samples(x))

    def score(self, X, y=None) -> float:
        """Mean log density of X."""
        return float(np.mean(self.score_samples(X)))

    # -- persistence --------------------------------------------------------------------------

    def save(self, path, *, overwrite: bool = False) -> Path:
        """Write the parameters and fitted values as JSON (exact float round trip)."""
        from drake_collab.io.tabular import _check_writable

        self._check_fitted()
        params = {
            k: (v.item() if isinstance(v, np.generic) else v)  # numpy scalars → JSON numbers
            for k, v in self.get_params(deep=False).items()
        }
        if not (params["random_state"] is None or isinstance(params["random_state"], int)):
            # A RandomState object has no JSON form; it only matters for refitting.
            params["random_state"] = None
        path = _check_writable(path, overwrite)
        doc = {
            "format": _FORMAT,
            "version": 1,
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
        path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        return path

    @classmethod
    def load(cls, path) -> HumanWorkspaceModel:
        """Read a model written by :meth:`save`."""
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise DataFormatError(f"not a JSON file ({e})", path=path) from None
        if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
            raise DataFormatError(f"not a saved {cls.__name__} (no format {_FORMAT!r})", path=path)
        try:
            model = cls(**doc["params"])
            model._check_params()
            fitted = doc["fitted"]
            missing = [k for k in _FITTED if k not in fitted]
            if missing:
                raise DataFormatError(f"missing fitted values {missing}", path=path)
            d = _DIMS[model.dims]
            model.weights_ = np.array(fitted["weights_"], dtype=float)
            model.means_ = np.array(fitted["means_"], dtype=float)
            model.covariances_ = np.array(fitted["covariances_"], dtype=float)
            model.n_components_ = int(fitted["n_components_"])
            model.bic_ = np.array(fitted["bic_"], dtype=float)
            model.n_components_grid_ = np.array(fitted["n_components_grid_"], dtype=int)
            model.n_features_in_ = int(fitted["n_features_in_"])
            model.converged_ = bool(fitted["converged_"])
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, DataFormatError):
                raise
            raise DataFormatError(
                f"bad model content ({type(e).__name__}: {e})", path=path
            ) from None
        k = model.n_components_
        if (
            model.weights_.shape != (k,)
            or model.means_.shape != (k, d)
            or model.covariances_.shape != (k, d, d)
            or not all(np.all(np.isfinite(a)) for a in (model.weights_, model.means_,
                                                         model.covariances_))  # fmt: skip
        ):
            raise DataFormatError(
                f"fitted arrays do not match {k} components in {d} dimensions", path=path
            )
        return model

    # -- plotting -----------------------------------------------------------------------------

    def plot(self, ax, points=None, *, n_std=(1.0, 2.0), color="C0", point_color="0.6"):
        """Draw the points and each component's n_std-σ ellipses (x, y marginal) on ``ax``.

        Args:
            ax: a matplotlib Axes (nothing is shown; the caller owns the figure).
            points: optional (N, 2|3) points [m] to scatter underneath.
            n_std: the σ levels of the ellipses.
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
