"""HumanWorkspaceModel: EM recovery, BIC, closed-form density, persistence, checks."""

import matplotlib

matplotlib.use("Agg")

import json  # noqa: E402
import warnings  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.special import logsumexp  # noqa: E402
from scipy.stats import multivariate_normal  # noqa: E402
from sklearn.exceptions import ConvergenceWarning  # noqa: E402
from sklearn.utils.estimator_checks import parametrize_with_checks  # noqa: E402

from drake_collab import Cell, DataFormatError, HumanWorkspaceModel, InvalidInputError  # noqa: E402
from drake_collab import synthetic as syn  # noqa: E402
from drake_collab.exceptions import NotFittedError  # noqa: E402
from drake_collab.workspace.model import (  # noqa: E402
    MIN_POINTS_PER_COMPONENT_PER_DIMENSION,
    WEIGHT_SUM_TOLERANCE,
)
from drake_collab.workspace.plausibility import (  # noqa: E402
    PlausibilityWarning,
    characteristic_length,
    check_scale,
)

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


def test_one_query_array_and_its_list_give_the_same_density(fitted):
    # A float array skips sklearn's validation (the search's one query per step); a list
    # goes through it: the two must agree to the bit.
    x = np.array([0.4, 0.1])
    assert fitted.density(x)[0] == fitted.density(x.tolist())[0]
    np.testing.assert_array_equal(fitted.log_density_gradient(x),
                                  fitted.log_density_gradient([x.tolist()]))  # fmt: skip
    with pytest.raises(InvalidInputError, match="NaN"):
        fitted.density(np.array([0.4, np.nan]))


def test_the_mahalanobis_distance_is_the_nearest_components_and_its_gradient_checks(fitted):
    # Against the closed form per component (Σ⁻¹ by numpy), and central differences.
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.uniform([0, -1], [1.5, 1], size=(100, 2)), fitted.means_[1]])
    d, grad = fitted.mahalanobis_with_gradient(pts)
    each = np.array([
        np.sqrt(np.einsum("mi,ij,mj->m", pts - mu, np.linalg.inv(cov), pts - mu))
        for mu, cov in zip(fitted.means_, fitted.covariances_, strict=True)
    ])  # fmt: skip
    np.testing.assert_allclose(d, each.min(axis=0), rtol=1e-12, atol=1e-12)
    assert d[-1] == pytest.approx(0.0, abs=1e-12) and np.all(grad[-1] == 0.0)  # at a mean
    h = 1e-6
    for axis in range(2):
        step = np.zeros(2)
        step[axis] = h
        numeric = (fitted.mahalanobis(pts[:-1] + step) - fitted.mahalanobis(pts[:-1] - step)) / (
            2 * h
        )
        np.testing.assert_allclose(grad[:-1, axis], numeric, rtol=1e-5, atol=1e-6)
    # A query so far away its distance overflows: infinitely far, no direction.
    far_d, far_grad = fitted.mahalanobis_with_gradient(np.array([[1e200, -1e200]]))
    assert far_d[0] == np.inf and np.all(far_grad == 0.0)


def test_a_refit_model_forgets_its_old_components():
    # The factors of the covariances are kept between queries: a second fit must not
    # answer with the first fit's.
    pts = sample_mixture()
    shift = np.zeros(pts.shape[1])
    shift[0] = 2.0  # [m] along x
    model = HumanWorkspaceModel(n_components=3, random_state=0).fit(pts)
    before = model.density(pts[:5])
    moved = model.fit(pts + shift).density(pts[:5] + shift)
    np.testing.assert_allclose(moved, before, rtol=1e-6)
    assert np.all(model.density(pts[:5]) < 1e-3 * before)
    np.testing.assert_allclose(model.density(pts[:5]), closed_form_density(model, pts[:5, :2]),
                               rtol=1e-10)  # fmt: skip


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
    cell = Cell.table_left()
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
    with pytest.raises(InvalidInputError, match=r"n_components=5 needs at least 100 distinct"):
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
# The model refuses fewer than 10·d distinct points per component (20 for "xy").
_FEW_POINTS = "the check fits 10 points; the model needs at least 20 for dims='xy'"


def _expected_failed_checks(estimator):
    return {
        "check_n_features_in_after_fitting": _WIDE_INPUT,
        "check_positive_only_tag_during_fit": _WIDE_INPUT,
        "check_estimators_dtypes": _WIDE_INPUT,
        "check_dtype_object": _WIDE_INPUT,
        "check_estimators_nan_inf": _FEW_POINTS,
    }


# The checks fit 20-30 points: enough for one component of a planar model.
@parametrize_with_checks(
    [
        HumanWorkspaceModel(random_state=0, max_components=3),
        HumanWorkspaceModel(n_components=1, covariance_type="diag", random_state=0),
    ],
    expected_failed_checks=_expected_failed_checks,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


@pytest.mark.parametrize("dims", ["xy", "xyz"])
def test_log_density_gradient_matches_finite_differences(dims):
    rng = np.random.default_rng(5)
    points = np.vstack(
        [rng.normal([0.5, -0.2, 1.0], 0.08, (200, 3)), rng.normal([0.9, 0.3, 0.9], 0.12, (200, 3))]
    )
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


# -- loading damaged files --------------------------------------------------------------------


def _saved_doc(fitted, tmp_path):
    return json.loads(fitted.save(tmp_path / "good.json").read_text())


def _set(*keys, value):
    def corrupt(doc):
        target = doc
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
        return doc

    return corrupt


def _scale_cov(doc, factor):
    doc["fitted"]["covariances_"][1] = (
        np.array(doc["fitted"]["covariances_"][1]) * factor
    ).tolist()
    return doc


@pytest.mark.parametrize(
    ("corrupt", "match"),
    [
        (lambda d: _scale_cov(d, 0.0), "covariance of component 1 is not positive definite"),
        (
            _set("fitted", "covariances_", 0, value=[[0.01, 0.02], [0.02, 0.01]]),
            r"component 0 is not positive definite: eigenvalues \[-0.01",
        ),
        (
            _set("fitted", "covariances_", 2, value=[[0.01, 0.002], [0.0, 0.01]]),
            "component 2 is not symmetric",
        ),
        (_set("fitted", "weights_", value=[0.7, 0.5, -0.2]), "component 2 has weight -0.2"),
        (_set("fitted", "weights_", value=[0.5, 0.3, 0.1]), "sum to 1.*they sum to 0.9"),
        (_set("fitted", "weights_", value=[0.5, 0.5]), r"weights_ must have shape \(3,\)"),
        (_set("fitted", "means_", value=[[0, 0, 0]] * 3), r"means_ must have shape \(3, 2\)"),
        (_set("fitted", "means_", 1, value=[float("nan"), 0.0]), "means_ must be finite"),
        (_set("fitted", "weights_", value="0.5 0.3 0.2"), "weights_ must be a numeric array"),
        (_set("fitted", "covariances_", value=[[1, 2], [3]]), "covariances_ must be a numeric"),
        (lambda d: d["fitted"].pop("means_") and d, r"missing fitted values \['means_'\]"),
        (_set("fitted", "n_components_", value="3"), "n_components_ must be an int"),
        (_set("fitted", "n_components_", value=2), "n_components_ = 2 but params say"),
        (_set("fitted", "n_components_grid_", value=[1, 2]), "n_components_grid_ must be"),
        (_set("fitted", "bic_", value=[1.0, 2.0]), r"bic_ must have shape \(1,\)"),
        (_set("fitted", "n_features_in_", value=5), "n_features_in_ must be 2 or 3"),
        (_set("fitted", "converged_", value="yes"), "converged_ must be true or false"),
        (_set("params", value=[1, 2]), "'params' must be a JSON object, got list"),
        (_set("params", "colour", value="red"), r"unknown params \['colour'\]"),
        (_set("params", "dims", value="yz"), "bad params: dims must be 'xy' or 'xyz'"),
        (_set("version", value=7), "unsupported version 7"),
        (lambda d: [d], "expected a JSON object .* got a list"),
    ],
)
def test_load_names_the_file_and_what_is_wrong(fitted, tmp_path, corrupt, match):
    doc = corrupt(_saved_doc(fitted, tmp_path))
    bad = tmp_path / "damaged.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(DataFormatError, match="damaged.json: .*" + match):
        HumanWorkspaceModel.load(bad)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "the file is empty"),
        (b"  \n", "the file is empty"),
        (b"\x89PNG\r\n\x1a\n\x00\xff", "not a readable UTF-8 text file"),
        (b"[" * 100_000, "not a JSON file"),
        (b'{"format": "drake_collab.HumanWorkspaceModel", "version": 1', "not a JSON file"),
    ],
)
def test_load_refuses_files_that_are_not_json_objects(tmp_path, content, match):
    bad = tmp_path / "model.json"
    bad.write_bytes(content)
    with pytest.raises(DataFormatError, match="model.json: " + match):
        HumanWorkspaceModel.load(bad)


def test_load_of_a_folder_or_missing_file(tmp_path):
    with pytest.raises(DataFormatError, match="not a readable"):
        HumanWorkspaceModel.load(tmp_path)
    with pytest.raises(FileNotFoundError):
        HumanWorkspaceModel.load(tmp_path / "absent.json")


def test_load_accepts_hand_written_weights_within_tolerance(fitted, tmp_path):
    doc = _saved_doc(fitted, tmp_path)
    doc["fitted"]["weights_"] = [0.5, 0.3, 0.2 + 0.5 * WEIGHT_SUM_TOLERANCE]
    path = tmp_path / "rounded.json"
    path.write_text(json.dumps(doc))
    np.testing.assert_array_equal(HumanWorkspaceModel.load(path).weights_, [0.5, 0.3, 0.2 + 5e-7])


def test_save_leaves_no_temporary_file(fitted, tmp_path):
    fitted.save(tmp_path / "m.json")
    fitted.save(tmp_path / "m.json", overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]


# -- what a fit needs -------------------------------------------------------------------------


@pytest.mark.parametrize(("n", "dims"), [(3, "xy"), (10, "xy"), (19, "xy"), (29, "xyz")])
def test_too_few_points_are_refused(n, dims):
    pts = np.random.default_rng(n).normal([0.5, 0.0, 1.0], 0.2, (n, 3))
    per = MIN_POINTS_PER_COMPONENT_PER_DIMENSION * (2 if dims == "xy" else 3)
    with pytest.raises(InvalidInputError, match=f"{n} points: .* at least {per} distinct points"):
        HumanWorkspaceModel(dims=dims).fit(pts)


@pytest.mark.parametrize(("n", "dims"), [(20, "xy"), (45, "xy"), (100, "xy"), (95, "xyz")])
def test_auto_tries_only_the_counts_the_points_support(n, dims):
    d = 2 if dims == "xy" else 3
    pts = np.random.default_rng(n).normal([0.5, 0.0, 1.0], 0.2, (n, 3))
    model = HumanWorkspaceModel(dims=dims, random_state=0).fit(pts)
    largest = min(8, n // (MIN_POINTS_PER_COMPONENT_PER_DIMENSION * d))
    np.testing.assert_array_equal(model.n_components_grid_, np.arange(1, largest + 1))
    assert model.n_components_ <= largest


def test_duplicates_do_not_count_as_points():
    distinct = np.random.default_rng(0).normal([0.5, 0.0], 0.2, (15, 2))
    pts = np.repeat(distinct, 10, axis=0)  # a marker "held" for 10 frames at each place
    with pytest.raises(InvalidInputError, match=r"150 points \(15 distinct\)"):
        HumanWorkspaceModel().fit(pts)


def test_explicit_count_needs_points_for_every_component():
    pts = sample_mixture(50)
    with pytest.raises(InvalidInputError, match="n_components=3 needs at least 60 distinct"):
        HumanWorkspaceModel(n_components=3).fit(pts)
    assert HumanWorkspaceModel(n_components=2, random_state=0).fit(pts).n_components_ == 2


@pytest.mark.parametrize(
    ("points", "dims", "match"),
    [
        (np.full((50, 3), [0.4, 0.2, 1.0]), "xy", r"all 50 points are identical .* \[0.4, 0.2\]"),
        (np.outer(np.linspace(0, 1, 50), [1.0, 2.0, 0.5]), "xy", "lie on a line"),
        (np.outer(np.linspace(0, 1, 50), [1.0, 2.0, 0.5]), "xyz", "lie on a line"),
        (
            np.column_stack([sample_mixture(60, with_z=False), np.full(60, 0.9)]),
            "xyz",
            r"lie on a plane \(constant heights\? use dims='xy'\).*\[0.0, 0.0, 1.0\]",
        ),
    ],
)
def test_degenerate_clouds_are_refused(points, dims, match):
    with pytest.raises(InvalidInputError, match=match):
        HumanWorkspaceModel(dims=dims).fit(points)


def test_a_typical_fit_issues_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        HumanWorkspaceModel(random_state=0, max_components=4).fit(sample_mixture(600))


@pytest.mark.parametrize(
    ("factor", "match"), [(1000.0, "more than a cell"), (0.002, "spread only 0.00")]
)
def test_implausible_extents_warn_unless_told(factor, match):
    pts = sample_mixture(200) * factor  # millimetres, or a 1 cm cloud
    with pytest.warns(PlausibilityWarning, match=match + ".*check_plausible=False"):
        HumanWorkspaceModel(n_components=1).fit(pts)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = HumanWorkspaceModel(n_components=1, check_plausible=False).fit(pts)
    np.testing.assert_allclose(model.means_[0], np.mean(pts[:, :2], axis=0))


def test_em_breakdown_is_explained():
    pts = np.random.default_rng(0).standard_cauchy((160, 2))  # a few points 1000 m out
    model = HumanWorkspaceModel(n_components=8, reg_covar=0.0, random_state=0,
                                check_plausible=False)  # fmt: skip
    with pytest.raises(InvalidInputError, match="EM failed with 8 components.*check their units"):
        model.fit(pts)


def test_convergence_warning_says_what_it_means():
    with pytest.warns(ConvergenceWarning, match="EM stopped before converging.*raise max_iter"):
        model = HumanWorkspaceModel(n_components=3, max_iter=1, random_state=0)
        model.fit(sample_mixture(400))
    assert not model.converged_


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"n_init": 0}, "n_init must be a positive int"),
        ({"max_iter": 2.5}, "max_iter must be a positive int"),
        ({"reg_covar": -1e-6}, "reg_covar must be a finite number >= 0"),
        ({"reg_covar": float("nan")}, "reg_covar must be a finite number >= 0"),
        ({"random_state": "seven"}, "random_state must be None, an int"),
        ({"random_state": -1}, r"random_state must be None, an int in \[0, 2\*\*32\)"),
        ({"check_plausible": "no"}, "check_plausible must be True or False"),
        ({"max_components": True}, "max_components must be a positive int"),
    ],
)
def test_bad_params_are_refused_before_fitting(params, match):
    with pytest.raises(InvalidInputError, match=match):
        HumanWorkspaceModel(**params).fit(sample_mixture(100))


# -- finite everywhere ------------------------------------------------------------------------


@pytest.mark.parametrize("dims", ["xy", "xyz"])
def test_log_density_and_gradient_are_finite_for_any_finite_query(dims):
    model = HumanWorkspaceModel(n_components=3, dims=dims, random_state=0).fit(sample_mixture(900))
    big = np.finfo(float).max
    x = np.array(
        [[0.6, -0.5, 1.0], [1e5, 0.0, 1.0], [1e200, 0.0, 1.0], [-1e160, 1e160, 1e160],
         [big, -big, big], [0.0, 0.0, -big]]
    )  # fmt: skip
    log_p = model.log_density(x)
    grad = model.log_density_gradient(x)
    assert np.all(np.isfinite(log_p)) and np.all(np.isfinite(grad))
    assert np.all(np.isfinite(model.density(x)))
    # Farther is less likely, and the gradient points back towards the people.
    assert log_p[0] > log_p[1] > -np.inf and log_p[2] <= log_p[1]
    assert grad[1, 0] < 0 and grad[2, 0] < 0 and grad[3, 0] > 0 and grad[3, 1] < 0


def test_far_queries_agree_with_the_closed_form_in_log_space(fitted):
    x = np.array([[30.0, -20.0], [300.0, 1e3], [-1e4, 5.0], [1e140, -1e140]])
    expected = logsumexp(
        [
            np.log(w) + multivariate_normal(mu, cov).logpdf(x)
            for w, mu, cov in zip(fitted.weights_, fitted.means_, fitted.covariances_, strict=True)
        ],
        axis=0,
    )
    assert np.all(np.isfinite(expected))
    np.testing.assert_allclose(fitted.log_density(x), expected, rtol=1e-12)


@pytest.mark.parametrize(
    "query", [[np.nan, 0.0], [0.0, np.inf], ["a", "b"], [[0.0, 0.0, 0.0, 0.0]]]
)
def test_non_finite_or_malformed_queries_raise(fitted, query):
    for method in (fitted.log_density, fitted.log_density_gradient, fitted.density):
        with pytest.raises(InvalidInputError):
            method(query)


# -- the workspace and the demonstration on one scale -----------------------------------------


def test_characteristic_length_known_answers_and_scaling():
    assert characteristic_length(np.array([[0.0, 0.0], [2.0, 0.0]])) == pytest.approx(2.0)
    far = np.array([[3.0, 4.0], [3.0, 4.0 + 1e-3]])
    assert characteristic_length(far) == pytest.approx(np.sqrt(25.0 + 4e-3 + 0.25e-6))
    pts = sample_mixture(300)
    assert characteristic_length(1000.0 * pts) == pytest.approx(1000.0 * characteristic_length(pts))
    model = HumanWorkspaceModel(n_components=1).fit(
        np.random.default_rng(0).normal(0, 0.1, (20000, 2))
    )
    assert characteristic_length(model) == pytest.approx(0.4, rel=0.02)  # 4σ, centred


def test_check_scale_catches_millimetres_beside_metres(fitted):
    demo = syn.handover(seed=0)
    pts = sample_mixture(300)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_scale(pts, demo) == []
        assert check_scale(fitted, demo) == []
    with pytest.warns(PlausibilityWarning, match=r"a factor [0-9.]+e\+0[23] apart.*metres"):
        problems = check_scale(pts * 1000.0, demo)
    assert len(problems) == 1
    mm_model = HumanWorkspaceModel(n_components=3, random_state=0, check_plausible=False)
    with pytest.raises(InvalidInputError, match="workspace and demonstration scales"):
        check_scale(mm_model.fit(pts * 1000.0), demo, strict=True)
    demo_mm = demo.human.positions * 1000.0
    with pytest.raises(InvalidInputError, match="are both in metres"):
        check_scale(fitted, demo_mm, strict=True)
    with pytest.raises(InvalidInputError, match="max_ratio"):
        check_scale(pts, demo, max_ratio=0.5)


def test_check_scale_leaves_a_users_own_density_alone():
    class FlatDensity:  # a WorkspaceDensity without mixture parameters
        def density(self, points):
            return np.ones(len(points))

        def log_density(self, points):
            return np.zeros(len(points))

        def log_density_gradient(self, points):
            return np.zeros_like(points)

    assert check_scale(FlatDensity(), syn.handover(seed=0)) == []
