"""Shared fixtures: the shipped robots (loaded once per session) and Drake's reference models."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# Figures in tests are only saved, never shown: no display is needed, whatever the machine.
os.environ.setdefault("MPLBACKEND", "Agg")


def drake_models_path() -> Path:
    """Where Drake's own model package is expected (beside the project, or $DRAKE_MODELS_PATH)."""
    env = os.environ.get("DRAKE_MODELS_PATH")
    return Path(env) if env else REPO.parent / "shared" / "drake_models"


@pytest.fixture(scope="session")
def drake_models() -> Path:
    path = drake_models_path()
    if not (path / "iiwa_description" / "urdf" / "iiwa14_no_collision.urdf").is_file():
        pytest.skip(
            f"Drake's model package not found at {path}; the reference tests need "
            "../shared/drake_models (or DRAKE_MODELS_PATH)"
        )
    return path


def realdata_path() -> Path:
    """Where other labs' recordings are expected (beside the project, or $DRAKE_COLLAB_REALDATA)."""
    env = os.environ.get("DRAKE_COLLAB_REALDATA")
    return Path(env) if env else REPO.parent / "shared" / "realdata"


@pytest.fixture(scope="session")
def realdata() -> Path:
    """The folder of real Motive/C3D/KTH files (never copied into the repository)."""
    path = realdata_path()
    if not (path / "README.md").is_file():
        pytest.skip(
            f"real recordings not found at {path} (../shared/realdata or DRAKE_COLLAB_REALDATA)"
        )
    return path


@pytest.fixture(scope="session")
def iiwa():
    from drake_collab import load_robot

    return load_robot("iiwa14")


@pytest.fixture(scope="session")
def lwr():
    from drake_collab import load_robot

    return load_robot("lwr4")


@pytest.fixture(scope="module")
def client():
    """A 2-worker Dask ``LocalCluster`` (processes, one thread each), one per test module."""
    distributed = pytest.importorskip("distributed", reason="the sweep needs dask[distributed]")
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.CRITICAL,
    )
    dask_client = distributed.Client(cluster, set_as_default=False)
    yield dask_client
    dask_client.close()
    cluster.close()
