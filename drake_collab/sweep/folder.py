"""The sweep's folder: claimed with a marker file, cleared of what killed writers left behind."""

from __future__ import annotations

import contextlib
import json
import re
import shutil
from collections.abc import Iterable
from pathlib import Path

from drake_collab._files import atomic_write
from drake_collab.exceptions import DataFormatError, InvalidInputError
from drake_collab.sweep.specs import FORMAT, ROBUST_DIR

__all__ = ["MARKER", "claim", "remove_temporaries"]

MARKER = "sweep.json"
"""The file that makes a folder a sweep's."""

_TEMPORARY = re.compile(r"\.(?P<target>.+)\.[A-Za-z0-9_]{8}(?P<suffix>\.[A-Za-z0-9]+)")
# atomic_directory's folders: ``.<name>.XXXXXXXX`` and ``.<name>.old.XXXXXXXX``.
_TEMPORARY_DIR = re.compile(r"\.(?P<target>.+?)(\.old)?\.[A-Za-z0-9_]{8}")


def remove_temporaries(
    out_dir: Path, names: Iterable[str], group_names: Iterable[str] = ()
) -> list[Path]:
    """Delete temporaries a killed writer left behind for the files and folders we write."""
    ours = {f"{name}.npz" for name in names} | {"summary.csv", "robust.csv", "index.html", MARKER}
    removed = []
    groups = set(group_names)
    for path in (out_dir / ROBUST_DIR).glob(".*") if groups else ():
        match = _TEMPORARY_DIR.fullmatch(path.name)
        if match is not None and match["target"] in groups and path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    for path in out_dir.glob(".*"):
        match = _TEMPORARY.fullmatch(path.name)
        if match is None or not path.is_file():
            continue
        target = match["target"]
        if target in ours or target.endswith(".png"):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


def claim(out_dir: Path) -> None:
    """Make ``out_dir`` a sweep folder, refusing a non-empty folder that is not one."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InvalidInputError(f"out_dir {out_dir} is a file, not a folder")
    marker = out_dir / MARKER
    if marker.is_file():
        try:
            doc = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise DataFormatError(f"not a sweep marker ({err})", path=marker) from err
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise DataFormatError(f"not a sweep marker (expected format {FORMAT!r})", path=marker)
        return
    if out_dir.exists() and any(out_dir.iterdir()):
        raise InvalidInputError(
            f"out_dir {out_dir} holds files but no {MARKER}: it is not a sweep's folder; "
            "choose a new or empty folder"
        )
    from drake_collab._version import __version__

    text = json.dumps({"format": FORMAT, "version": __version__}) + "\n"
    atomic_write(marker, lambda tmp: tmp.write_text(text, encoding="utf-8"))
