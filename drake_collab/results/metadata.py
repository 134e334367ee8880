"""Facts about the run that found a placement: :class:`RunMetadata`, saved in the result's JSON."""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from typing import Any

from drake_collab.exceptions import DataFormatError

__all__ = ["RunMetadata"]


@dataclass(frozen=True)
class RunMetadata(Mapping[str, Any]):
    """What a :class:`~drake_collab.PlacementResult` records about its run.

    Attributes:
        workers: processes the restarts ran in (1: this process).
        joint_margin_relaxed: no placement kept every joint its margin from its
            limits at every frame, so the margin was relaxed.
        multi_take: for a take of ``optimize_placement`` over several takes: the
            record that ties it to the others (index, count, summed cost, best
            restart; written and checked by :class:`~drake_collab.MultiTakeResult`).
        sweep: for a result of a sweep: its record (the job, the inputs' hash,
            the summary row; written and read by :mod:`drake_collab.sweep.records`).
        path_program: for a tool path whose search answer missed reach, safety or
            the joints: the repair program's record (``starts`` tried, 0 where
            Drake's exact distances found those levels met already, the one that
            ``won``, None if none did, its ``seconds``;
            :mod:`drake_collab.search.path_program`).

    None where it does not apply (a result built by hand). Read-only as a
    mapping too (``metadata["workers"]``, ``metadata.get("sweep")``), holding
    the fields that are set, as the JSON object it is saved as: :meth:`to_json`
    / :meth:`from_json`. A file whose metadata holds a key not listed here is
    refused (:class:`~drake_collab.exceptions.DataFormatError`), not read in part.
    """

    workers: int | None = None
    joint_margin_relaxed: bool | None = None
    multi_take: dict[str, Any] | None = None
    sweep: dict[str, Any] | None = None
    path_program: dict[str, Any] | None = None

    # ------------------------------------------------------------ the mapping view
    def __getitem__(self, key: str) -> Any:
        value = getattr(self, key, None) if key in _NAMES else None
        if value is None:
            raise KeyError(key)
        return value

    def __iter__(self) -> Iterator[str]:
        return (name for name in _NAMES if getattr(self, name) is not None)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    # ------------------------------------------------------------ JSON
    def to_json(self) -> dict[str, Any]:
        """The JSON object saved in the result's ``meta`` entry (fields that are set)."""
        return {name: getattr(self, name) for name in self}

    @classmethod
    def from_json(cls, doc: object, *, path: str | os.PathLike[str] | None = None) -> RunMetadata:
        """The metadata a result file holds; :class:`DataFormatError` naming what is wrong.

        ``doc`` is the JSON object :meth:`to_json` wrote (or an older file's, the
        same keys); ``path``: the file, for the error.
        """
        if isinstance(doc, RunMetadata):
            return doc
        if not isinstance(doc, Mapping):
            raise DataFormatError("'metadata' must be a JSON object", path=path)
        unknown = sorted(str(k) for k in doc if k not in _NAMES)
        if unknown:
            raise DataFormatError(
                f"'metadata' holds unknown keys {unknown} (known: {list(_NAMES)})", path=path
            )
        workers = doc.get("workers")
        if workers is not None and (
            not isinstance(workers, int) or isinstance(workers, bool) or workers < 0
        ):
            raise DataFormatError(
                f"'metadata.workers' must be an integer >= 0, got {workers!r}", path=path
            )
        relaxed = doc.get("joint_margin_relaxed")
        if relaxed is not None and not isinstance(relaxed, bool):
            raise DataFormatError(
                f"'metadata.joint_margin_relaxed' must be true or false, got {relaxed!r}",
                path=path,
            )
        records: dict[str, dict[str, Any] | None] = {}
        for key in ("multi_take", "sweep", "path_program"):
            value = doc.get(key)
            if value is not None and not isinstance(value, Mapping):
                raise DataFormatError(
                    f"'metadata.{key}' must be a JSON object, got {value!r}", path=path
                )
            records[key] = None if value is None else dict(value)
        return cls(
            workers=workers,
            joint_margin_relaxed=relaxed,
            multi_take=records["multi_take"],
            sweep=records["sweep"],
            path_program=records["path_program"],
        )


_NAMES = tuple(f.name for f in fields(RunMetadata))
