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
    import dask  # noqa: PLC0415 - with distributed, which the skip above checks

    # A LocalCluster closes for good the nanny of a worker that has not re-registered
    # within `lost-worker-timeout` (15 s) of its removal. The module restarts and kills
    # workers mid-job on 2 loaded cores, where a restart (4 s to kill the busy worker,
    # then a fresh process) took longer: measured, one nanny closed in two of two runs
    # of this module in a fresh clone; with 60 s, it passed.
    with dask.config.set({"distributed.deploy.lost-worker-timeout": "60s"}):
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
