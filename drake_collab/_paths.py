"""Why a path the user gave is not a file we can read: missing, a symlink loop, a folder, ...

``Path.is_file()`` is False for a missing file, a dangling symlink and a symlink
loop alike, so "no such file" would be wrong for two of them. Every reader that
checks its input first asks :func:`not_a_file` for the reason.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

__all__ = ["not_a_file"]


def not_a_file(path: str | os.PathLike[str]) -> str | None:
    """None when ``path`` is a readable regular file (or a link to one), else why not.

    The reason is a phrase to follow the path in a message: ``"no such file"``,
    ``"a symlink loop (…)"``, ``"a broken symlink to …"``, ``"a folder, not a
    file"``, ``"not a regular file"``, or ``"cannot be read (…)"``.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "a symlink loop (a link that leads back to itself)"
        if err.errno in (errno.ENOENT, errno.ENOTDIR):
            if path.is_symlink():
                try:
                    target = os.readlink(path)
                except OSError:  # pragma: no cover - it was a link a moment ago
                    target = "?"
                return f"a broken symlink to {target!r}, which does not exist"
            return "no such file"
        return f"cannot be read ({err.strerror})"
    if stat.S_ISDIR(mode):
        return "a folder, not a file"
    if not stat.S_ISREG(mode):
        return "not a regular file"
    return None
