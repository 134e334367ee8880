"""Keep Drake's native code from taking the process down.

Two things Drake does that Python code cannot catch the usual way:

* a model file whose ``<include>`` (or a model directives file whose
  ``add_directives``/``add_model``) leads back to itself makes Drake's parser
  recurse until the process segfaults. :func:`check_includes` follows the
  includes first, in Python, and refuses a cycle by name.
* a failed C++ assertion (``DRAKE_DEMAND``: a URDF with lower > upper limits,
  Toppra asked for an absurdly slow timing, ...) reaches Python as
  ``SystemExit`` (which ``except Exception`` misses: the CLI died with
  ``Failure at bazel-out/...``, a Dask worker was killed), sometimes as a
  ``RuntimeError`` with the same text. :func:`drake_failures` turns both into
  :class:`~drake_collab.exceptions.DrakeFailureError` naming the operation and
  Drake's failed condition. It is used at the boundaries: the CLI's top level,
  :func:`~drake_collab.drake.retime.retime`, a sweep's worker task.

Private, in the lowest layer: it imports no pydrake of its own.
"""

from __future__ import annotations

import contextlib
import os
import re
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterator, Mapping
from pathlib import Path

from drake_collab.exceptions import DrakeCollabError, DrakeFailureError, InvalidInputError

__all__ = ["check_includes", "drake_failure_text", "drake_failures"]

_FAILURE = re.compile(
    r"Failure at (?P<file>\S+?):(?P<line>[0-9]+) in (?P<where>\S+?): (?P<what>.*)", re.DOTALL
)


def drake_failure_text(err: BaseException) -> str | None:
    """Drake's "Failure at ..." text if ``err`` is one of its C++ assertion failures, else None."""
    if isinstance(err, SystemExit):
        text = err.code if isinstance(err.code, str) else None
    elif isinstance(err, RuntimeError) and not isinstance(err, DrakeCollabError):
        text = str(err)
    else:
        return None
    if text is None or "Failure at " not in text:
        return None
    return text[text.index("Failure at ") :].strip()


def _short(text: str) -> str:
    """Drake's failure without its build paths: the condition, the function, file:line."""
    match = _FAILURE.match(text)
    if match is None:
        return " ".join(text.split())
    what = " ".join(match["what"].split()).rstrip(".")
    return f"{what} in {match['where']} ({os.path.basename(match['file'])}:{match['line']})"


@contextlib.contextmanager
def drake_failures(what: str | None = None) -> Iterator[None]:
    """Turn Drake's C++ assertion failures inside the block into :class:`DrakeFailureError`.

    ``what`` names the operation (``"retiming the joint path"``; none where the
    caller's message already says it); the message adds Drake's failed
    condition. Any other ``SystemExit`` (``sys.exit(0)``) passes unchanged.
    Usable as a decorator too.
    """
    try:
        yield
    except (SystemExit, RuntimeError) as err:
        text = drake_failure_text(err)
        if text is None:
            raise
        prefix = "" if what is None else f"{what}: "
        raise DrakeFailureError(
            f"{prefix}Drake stopped on one of its internal checks ({_short(text)}); the values "
            "it was given are invalid (e.g. joint limits with lower > upper, a limit <= 0 or "
            "far too small)"
        ) from err


# ------------------------------------------------------------------------------ includes
def _resolve(uri: str, base: Path | None, packages: Mapping[str, Path]) -> Path | None:
    """The local file ``uri`` names (relative to the folder ``base``), or None if unknown."""
    uri = uri.strip()
    if uri.startswith("package://"):
        name, _, rest = uri[len("package://") :].partition("/")
        folder = packages.get(name)
        if folder is None:
            return None  # (a remote package: Drake fetches or refuses it; nothing to follow)
        path = folder / rest
    elif uri.startswith("file://"):
        path = Path(uri[len("file://") :])
    elif "://" in uri:
        return None
    else:
        path = Path(uri)
        if not path.is_absolute():
            path = (base or Path.cwd()) / path
    try:
        path = Path(os.path.realpath(path))
        return path if path.is_file() else None
    except OSError:
        return None


def _included_uris(path: Path) -> list[str]:
    """The URIs ``path`` includes: SDF/URDF ``<include><uri>``, directives' ``file:``."""
    try:
        if path.name.endswith((".yaml", ".yml")):
            import yaml

            with open(path, encoding="utf-8") as f:
                doc = yaml.safe_load(f)
            found: list[str] = []
            stack: list[object] = [doc]
            while stack:
                node = stack.pop()
                if isinstance(node, Mapping):
                    for key, value in node.items():
                        if key == "file" and isinstance(value, str):
                            found.append(value)
                        else:
                            stack.append(value)
                elif isinstance(node, list):
                    stack.extend(node)
            return found
        if path.stat().st_size > 64 * 2**20:
            return []  # (not a model file we can follow; Drake will say what it is)
        root = ElementTree.parse(path).getroot()
    except Exception:  # noqa: BLE001 - unreadable or malformed: Drake's parser reports it
        return []
    uris = []
    for element in root.iter():
        if not isinstance(element.tag, str) or element.tag.rsplit("}", 1)[-1] != "include":
            continue
        for child in element:
            if isinstance(child.tag, str) and child.tag.rsplit("}", 1)[-1] == "uri" and child.text:
                uris.append(child.text)
    return uris


def check_includes(
    url: str | os.PathLike[str],
    packages: Mapping[str, str | os.PathLike[str]] | None = None,
    *,
    kind: str = "model",
    error: type[DrakeCollabError] = InvalidInputError,
) -> None:
    """Refuse a model file whose includes lead back to a file already being included.

    Args:
        url: a model file path or a ``package://``/``file://`` URL (SDF, URDF, XML,
            ``.dmd.yaml``).
        packages: ROS packages, name -> local folder (our ``drake_collab_models``
            is known); an include in a package not listed is not followed.
        kind: what the file is, for the message ("robot model", "SDF").
        error: the exception class raised.

    Raises:
        InvalidInputError (or ``error``): naming the chain of files, e.g.
        ``a.sdf -> b.sdf -> a.sdf``.
    """
    from drake_collab._packages import MODELS_PACKAGE, models_path

    folders = {MODELS_PACKAGE: models_path()}
    folders.update({str(k): Path(v) for k, v in (packages or {}).items()})
    start = _resolve(os.fspath(url), None, folders)
    if start is None:
        return
    finished: set[Path] = set()
    # Depth-first, without recursion: (file, its includes not yet followed, chain to it).
    stack: list[tuple[Path, list[Path]]] = []
    on_chain: list[Path] = []

    def enter(path: Path) -> None:
        children = [
            child
            for child in (_resolve(u, path.parent, folders) for u in _included_uris(path))
            if child is not None
        ]
        stack.append((path, children[::-1]))
        on_chain.append(path)

    enter(start)
    while stack:
        path, children = stack[-1]
        if not children:
            stack.pop()
            on_chain.pop()
            finished.add(path)
            continue
        child = children.pop()
        if child in on_chain:
            loop = on_chain[on_chain.index(child) :] + [child]
            raise error(
                f"{kind} file {url}: its includes form a cycle ("
                + " -> ".join(str(p) for p in loop)
                + "); Drake's parser would recurse until the process crashes"
            )
        if child not in finished:
            enter(child)
