"""An exported Meshcat page really draws a 3D scene: headless Chromium screenshots it.

Needs a ``chromium`` (or ``chromium-browser``) binary. Without one the test is
skipped, except under CI (``CI=true``), where it fails: .ci/run installs Chromium.

How the page is rendered without a GPU or display (checked with Debian's
Chromium 156): ``--headless`` (the new headless mode) with ``--disable-gpu``
and WebGL on SwiftShader, the CPU implementation, requested explicitly with
``--use-angle=swiftshader --enable-unsafe-swiftshader`` (newer Chromiums no
longer fall back to it silently for WebGL). ``--no-sandbox`` because CI runs
as root; the ``--disable-*``/``--no-first-run`` flags and a fresh
``--user-data-dir`` keep it offline and stateless. ``--virtual-time-budget``
lets the page's scripts (the inlined viewer replays its scene from ``data:``
URLs) run to completion before the screenshot. Without WebGL the page is one
uniform colour, so "not uniform and has coloured pixels" means three.js drew.
"""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest

from drake_collab import Cell, optimize_placement
from drake_collab.report import meshcat as viz

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--no-first-run",
    "--no-default-browser-check",
    "--hide-scrollbars",
    "--disable-dev-shm-usage",
    "--window-size=800,600",
    "--virtual-time-budget=500",
)


def _chromium() -> str:
    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    if binary is None:
        reason = "no chromium/chromium-browser binary on PATH (apt-get install chromium)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {reason}: the browser test must run in CI")
        pytest.skip(reason)
    return binary


def screenshot(html, png, tmp_path, *, attempts: int = 3) -> np.ndarray:
    """Screenshot ``html`` into ``png`` with headless Chromium; the (H, W, 3) pixels in [0, 1]."""
    import matplotlib.image

    binary = _chromium()
    log = ""
    for attempt in range(attempts):  # a headless browser under load can drop a screenshot
        profile = tmp_path / f"chromium-profile-{attempt}"
        profile.mkdir()
        command = [
            binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}",
            html.resolve().as_uri(),
        ]  # fmt: skip
        try:
            run = subprocess.run(command, capture_output=True, text=True, timeout=30)
            log = (run.stdout + run.stderr)[-2000:]
        except subprocess.TimeoutExpired as err:
            log = f"timed out after {err.timeout} s"
        if png.is_file() and png.stat().st_size > 0:
            return np.asarray(matplotlib.image.imread(png))[..., :3]
    pytest.fail(f"chromium wrote no screenshot after {attempts} attempts; its output:\n{log}")


@pytest.fixture(scope="module")
def result_html(iiwa, tmp_path_factory):
    _chromium()
    from test_visualization import tiny_problem

    demo, model = tiny_problem(iiwa)
    result = optimize_placement(
        demo, model, robot=iiwa, restarts=1, max_iterations=3, progress=False
    )
    meshcat = viz.start_meshcat()
    viz.show_result(meshcat, result, robot=iiwa, workspace_model=model, cell=Cell.table_left())
    return viz.export_html(meshcat, tmp_path_factory.mktemp("browser") / "result.html")


def test_exported_page_draws_a_nonblank_scene(result_html, tmp_path):
    pixels = screenshot(result_html, tmp_path / "result.png", tmp_path)
    assert pixels.shape == (600, 800, 3)
    scene = pixels[40:]  # below the viewer's "Open Controls" bar
    assert scene.std() > 0.02, "the page is (nearly) uniform: WebGL drew nothing"
    # The robot (orange links), the table (wood) and the markers are saturated
    # colours; the empty viewer is grey background and grid only.
    saturation = scene.max(axis=-1) - scene.min(axis=-1)
    assert np.count_nonzero(saturation > 0.25) > 500
