"""HumanWorkspaceModel: EM recovery, BIC, closed-form density, persistence, checks."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.stats import multivariate_normal  # noqa: E402
from sklearn.utils.estimator_checks import parametrize_with_checks  # noqa: E402

from drake_collab import (  # noqa: E402
    DataFormatError,
    HumanWorkspaceModel,
    InvalidInputError,
    NotFittedError,
)
from drake_collab import synthetic as syn  # noqa: E402

WEIGHTS = np.array([0.5, 0.3, 0.2])
MEANS = np.array([[0.6, -0.5], [1.2, 0.3], [0.4, 0.6]])
COVS = np.array(
    [
        [[0.010, 0.003], [0.003, 0.006]],
        [[0.004, 0.0], [0.0, 0.012]],
        [[0.006, -0.002], [-0.002, 0.005]],
    ]
)


def sample_mixture(n=3000, seed=0, with_z=True):
    rng = np.random.default_rng(seed)
    labels = rng.choice(3, size=n, p=WEIGHTS)
    xy = np.array([rng.multivariate_normal(MEANS[k], COVS[k]) for k in labels])
    if not with_z:
        return xy
    return np.column_stack([xy, rng.normal(1.0, 0.05, n)])


def closed_form_density(model, points):
    return sum(
        w * multivariate_normal(mu, cov).pdf(points)
        for w, mu, cov in zip(model.weights_, model.means_, model.covariances_, strict=True)
    )


@pytest.fixture(scope="module")
def fitted():
    return HumanWorkspaceModel(n_components=3, random_state=0).fit(sample_mixture())


# -- learning ---------------------------------------------------------------------------------


def test_em_recovers_a_known_mixture(fitted):
    assert fitted.n_components_ == 3
    order = [int(np.argmin(np.linalg.norm(fitted.means_ - m, axis=1))) for m in MEANS]
    assert sorted(order) == [0, 1, 2]
    np.testing.assert_allclose(fitted.means_[order], MEANS, atol=0.03)
    np.testing.assert_allclose(fitted.weights_[order], WEIGHTS, atol=0.05)
    np.testing.assert_allclose(fitted.covariances_[order], COVS, atol=0.003)


def test_bic_picks_three_on_three_clusters():
    model = HumanWorkspaceModel(random_state=0, max_components=6).fit(sample_mixture(1500))
    assert model.n_components_ == 3
    np.testing.assert_array_equal(model.n_components_grid_, [1, 2, 3, 4, 5, 6])
    assert model.bic_.shape == (6,) and np.argmin(model.bic_) == 2


def test_density_is_the_weighted_sum_of_gaussians(fitted):
    pts = np.random.default_rng(1).uniform([0, -1], [1.5, 1], size=(200, 2))
    np.testing.assert_allclose(fitted.density(pts), closed_form_density(fitted, pts), rtol=1e-10)
    np.testing.assert_allclose(fitted.log_density(pts), np.log(closed_form_density(fitted, pts)))
    np.testing.assert_allclose(fitted.score_samples(pts), fitted.log_density(pts))


@pytest.mark.parametrize("covariance_type", ["diag", "spherical", "tied"])
def test_covariances_are_always_full_matrices(covariance_type):
    model = HumanWorkspaceModel(n_components=3, covariance_type=covariance_type, random_state=0)
    model.fit(sample_mixture(800))
    assert model.covariances_.shape == (3, 2, 2)
    pts = sample_mixture(50, seed=4, with_z=False)
    np.testing.assert_allclose(model.density(pts), closed_form_density(model, pts), rtol=1e-10)


def test_xy_model_takes_xy_of_any_input(fitted):
    pts3 = sample_mixture(20, seed=2)
    np.testing.assert_array_equal(fitted.density(pts3), fitted.density(pts3[:, :2]))
    one = fitted.density(pts3[0])
    assert one.shape == (1,) and one[0] == fitted.density(pts3[:1, :2])[0]
    assert fitted.density(pts3[0, :2])[0] == one[0]


def test_xyz_model_uses_heights():
    pts = sample_mixture(1000)
    model = HumanWorkspaceModel(n_components=3, dims="xyz", random_state=0).fit(pts)
    assert model.means_.shape == (3, 3)
    np.testing.assert_allclose(model.means_[:, 2], 1.0, atol=0.01)
    low, high = pts[:5].copy(), pts[:5].copy()
    low[:, 2] = 0.3
    assert np.all(model.density(low) < model.density(high))
    with pytest.raises(InvalidInputError, match="n_features = 2.*expects 3"):
        model.density(pts[:5, :2])


def test_fits_synthetic_workspace_recording():
    cell = syn.Cell.table_left()
    pts = syn.workspace_recording(cell, num_points=1500, seed=0)
    model = HumanWorkspaceModel(random_state=0, max_components=4).fit(pts)
    spots = np.asarray(cell.work_spots)[:, :2]
    table = np.array([list(cell.tables[0].center)])
    assert np.all(model.density(spots) > 10 * model.density(table)[0])


# -- persistence ------------------------------------------------------------------------------


def test_save_load_round_trip_is_exact(fitted, tmp_path):
    path = fitted.save(tmp_path / "model.json")
    loaded = HumanWorkspaceModel.load(path)
    assert loaded.get_params() == fitted.get_params()
    for name in ("weights_", "means_", "covariances_", "bic_", "n_components_grid_"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(fitted, name))
    pts = sample_mixture(100, seed=3)
    np.testing.assert_allclose(loaded.density(pts), fitted.density(pts), rtol=1e-12, atol=0)
    with pytest.raises(InvalidInputError, match="already exists"):
        fitted.save(path)


def test_load_rejects_bad_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataFormatError, match="bad.json.*not a JSON file"):
        HumanWorkspaceModel.load(bad)
    bad.write_text('{"format": "something else"}')
    with pytest.raises(DataFormatError, match="not a saved HumanWorkspaceModel"):
        HumanWorkspaceModel.load(bad)


# -- errors -----------------------------------------------------------------------------------


def test_bad_inputs():
    pts = sample_mixture(100)
    with pytest.raises(NotFittedError, match="not fitted"):
        HumanWorkspaceModel().density(pts)
    with_nan = pts.copy()
    with_nan[3, 0] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        HumanWorkspaceModel().fit(with_nan)
    with pytest.raises(InvalidInputError, match=r"fewer points \(4\) than components \(5\)"):
        HumanWorkspaceModel(n_components=5).fit(pts[:4])
    with pytest.raises(InvalidInputError, match="n_features = 4"):
        HumanWorkspaceModel().fit(np.zeros((10, 4)))
    with pytest.raises(InvalidInputError, match="dims must be 'xy' or 'xyz'"):
        HumanWorkspaceModel(dims="yz").fit(pts)
    with pytest.raises(InvalidInputError, match="n_components must be 'auto' or a positive int"):
        HumanWorkspaceModel(n_components=0).fit(pts)


# -- plotting ---------------------------------------------------------------------------------


def test_plot_draws_points_and_two_ellipses_per_component(fitted):
    fig, ax = plt.subplots()
    try:
        out = fitted.plot(ax, points=sample_mixture(100))
        assert out is ax
        assert len(ax.patches) == 2 * fitted.n_components_
        assert len(ax.collections) == 1  # the scatter of points
    finally:
        plt.close(fig)


# -- scikit-learn conventions -----------------------------------------------------------------

# The model is a density over 2-D/3-D positions, so it refuses inputs with more
# columns; these checks feed such data (iris' 4 features, 5 or 10 random features).
_WIDE_INPUT = "the checks use 4-10 features; the model takes (x, y) or (x, y, z) positions"


def _expected_failed_checks(estimator):
    return {
        "check_n_features_in_after_fitting": _WIDE_INPUT,
        "check_positive_only_tag_during_fit": _WIDE_INPUT,
        "check_estimators_dtypes": _WIDE_INPUT,
        "check_dtype_object": _WIDE_INPUT,
    }


@parametrize_with_checks(
    [
        HumanWorkspaceModel(random_state=0, max_components=3),
        HumanWorkspaceModel(n_components=2, covariance_type="diag", random_state=0),
    ],
    expected_failed_checks=_expected_failed_checks,
    xfail_strict=True,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


@pytest.mark.parametrize("dims", ["xy", "xyz"])
def test_log_density_gradient_matches_finite_differences(dims):
    rng = np.random.default_rng(5)
    points = np.vstack([rng.normal([0.5, -0.2, 1.0], 0.08, (200, 3)),
                        rng.normal([0.9, 0.3, 0.9], 0.12, (200, 3))])
    model = HumanWorkspaceModel(n_components=2, dims=dims, random_state=0).fit(points)
    x = np.array([[0.7, 0.0, 0.95], [1.5, -1.0, 0.5], [0.5, -0.2, 1.0]])
    grad = model.log_density_gradient(x)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (model.log_density(x + e) - model.log_density(x - e)) / (2 * h)
        np.testing.assert_allclose(grad[:, k], fd, rtol=1e-6, atol=1e-6)
    if dims == "xy":
        np.testing.assert_array_equal(grad[:, 2], 0.0)
