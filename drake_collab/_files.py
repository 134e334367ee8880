"""Writing files without losing anything a user gave us.

One place for "refuse to overwrite unless told" and "write atomically": every
writer in the toolkit (results, demos, point clouds, models, reports, HTML)
goes through :func:`checked_output`, :func:`atomic_write`,
:func:`atomic_directory` or an :class:`OutputSet`, so that

* only a regular file (or a new path) is ever written: a folder, a device, a
  FIFO or a socket at the path is refused by name (``--overwrite`` included);
  a symbolic link to a regular file is written through (the link stays);
* a run that fails half-way never leaves a half-written file where a good one
  was;
* a file we write gets the mode ``open()`` would give it: ``0666 & ~umask``
  for a new file, the old file's mode for a replaced one;
* the temporary files and folders are named
  ``.<target>.drake_collab-tmp-<pid>-<host>-<random>[<suffix>]`` (and
  ``-old-`` for a folder being replaced): ours, for that target, owned by that
  process on that machine. A write of the same target later removes the ones
  whose process is dead (:func:`remove_stale_temporaries`); a stale ``-old-``
  folder whose target is missing is moved back, not deleted;
* several files of one command are one unit (:class:`OutputSet`): written into
  a staging folder beside the targets, checked before any work, and moved into
  place together at the end.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import socket
import stat
import zlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from types import TracebackType

from drake_collab.exceptions import InvalidInputError

__all__ = [
    "OutputSet",
    "atomic_directory",
    "atomic_write",
    "checked_output",
    "remove_stale_temporaries",
    "temporary_name",
]

PathLike = str | os.PathLike[str]

# The mark of our temporary names: ``.<target>.drake_collab-<kind>-<pid>-<host>-<random>``.
_MARK = "drake_collab"
_KINDS = ("tmp", "old")
_HOST = f"{zlib.crc32(socket.gethostname().encode('utf-8', 'replace')) & 0xFFFFFF:06x}"
_OWNED = re.compile(
    r"(?P<kind>tmp|old)-(?P<pid>[0-9]+)-(?P<host>[0-9a-f]{6})-[0-9a-f]{8}(?P<suffix>\.[^.]*)?"
)
# Mode bits of a file open() creates (before the umask), and of a folder mkdir() creates.
_FILE_MODE = 0o666
_FOLDER_MODE = 0o777


# ---------------------------------------------------------------------------- names
def temporary_name(target: PathLike, *, kind: str = "tmp", suffix: str = "") -> str:
    """The name of a temporary beside ``target`` owned by this process (no file is made)."""
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
    name = Path(target).name
    return f".{name}.{_MARK}-{kind}-{os.getpid()}-{_HOST}-{secrets.token_hex(4)}{suffix}"


def _owner_is_dead(pid: int) -> bool:
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, someone else's
        return False
    except OverflowError:  # not a pid this system can have
        return True
    return False


def remove_stale_temporaries(target: PathLike) -> list[Path]:
    """Remove our temporaries for ``target`` whose owning process is dead; return them.

    Only names of the form :func:`temporary_name` gives, for exactly this
    target, made on this machine, by a process that no longer exists: a
    user's own dot-files, another target's temporaries and a live writer's are
    left alone. A stale ``-old-`` folder (a replaced folder whose swap was
    killed) is moved back to ``target`` when ``target`` is missing.
    """
    target = Path(target)
    prefix = f".{target.name}.{_MARK}-"
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent if str(target.parent) else "."))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        match = _OWNED.fullmatch(entry.name[len(prefix) :])
        if match is None or match["host"] != _HOST or not _owner_is_dead(int(match["pid"])):
            continue
        path = Path(entry.path)
        with contextlib.suppress(OSError):
            if match["kind"] == "old" and entry.is_dir(follow_symlinks=False):
                inner = path / target.name
                if not os.path.lexists(target) and inner.is_dir():
                    os.rename(inner, target)  # the user's folder comes back
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path)
            else:
                path.unlink()
            removed.append(path)
    return removed


# ---------------------------------------------------------------------------- checks
def _kind_of(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a named pipe (FIFO)"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return "not a regular file"


def _check_parents(path: Path) -> None:
    for parent in path.parents:
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise InvalidInputError(f"{path}: {parent} is a file, not a folder")
            return


def _writable_folder(path: Path, what: Path) -> None:
    """Refuse (naming ``what``) unless files can be made in the folder ``path``."""
    if not os.access(path, os.W_OK | os.X_OK):
        raise InvalidInputError(
            f"{what}: cannot write into {path} (no permission, or a read-only file system)"
        )


def checked_output(path: PathLike, *, overwrite: bool = False) -> Path:
    """``path`` as a :class:`Path`, checked as a place to write a regular file.

    Raises :class:`InvalidInputError` when something other than a regular file
    is at ``path`` (a folder, a device, a FIFO, a socket, a dangling link),
    when a parent is a file, when the folder is not writable, or when ``path``
    exists and ``overwrite`` is False. A missing parent folder is created. A
    symbolic link to a regular file gives the file it points to (written
    through, the link stays).
    """
    path = Path(path)
    if path.is_symlink():
        if not path.exists():
            raise InvalidInputError(f"{path} is a symbolic link to nothing; give a file to write")
        path = path.resolve()
    _check_parents(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise InvalidInputError(f"{path}: cannot check it ({err.strerror})") from err
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise InvalidInputError(f"{path} is a folder; give a file name to write")
        if not stat.S_ISREG(st.st_mode):
            raise InvalidInputError(
                f"{path} is {_kind_of(st.st_mode)}, not a regular file: only a regular file "
                "(or a new path) is written, never replaced by one"
            )
        if not overwrite:
            raise InvalidInputError(f"{path} already exists; pass overwrite=True to replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidInputError(f"{path}: cannot create its folder ({err.strerror})") from err
    _writable_folder(path.parent, path)
    return path


def _same_file(a: PathLike, b: PathLike) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(os.path.realpath(a)) == os.path.abspath(os.path.realpath(b))


# ---------------------------------------------------------------------------- moving
def _place_new(source: Path, target: Path) -> None:
    """Put ``source`` at ``target`` only if nothing is there (FileExistsError otherwise).

    A hard link is exclusive creation; on a file system without hard links the
    check and the rename are two steps.
    """
    try:
        os.link(source, target, follow_symlinks=False)
    except FileExistsError:
        raise
    except OSError as err:
        if err.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV,
                             errno.EMLINK, errno.ENOSYS, errno.EACCES):  # fmt: skip
            raise
        if os.path.lexists(target):
            raise FileExistsError(errno.EEXIST, "File exists", str(target)) from None
        os.rename(source, target)
    else:
        source.unlink()


def _replace(source: Path, target: Path) -> None:
    """Replace the regular file (or nothing) at ``target`` by ``source``, keeping its mode."""
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        st = None
    if st is not None:
        if not stat.S_ISREG(st.st_mode):
            raise InvalidInputError(
                f"{target} became {_kind_of(st.st_mode)} while it was being written; "
                "only a regular file is replaced"
            )
        with contextlib.suppress(OSError):
            os.chmod(source, stat.S_IMODE(st.st_mode))
    os.replace(source, target)


def _user_error(target: Path, err: OSError) -> InvalidInputError:
    return InvalidInputError(f"{target}: cannot write it ({err.strerror or err})")


def atomic_write(
    path: PathLike,
    write: Callable[[Path], object],
    *,
    overwrite: bool = False,
    suffix: str | None = None,
) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then move it into place.

    ``suffix`` is the temporary file's suffix (some writers, like
    ``numpy.savez``, add their own when it is missing); default: ``path``'s.
    The temporary file is removed if ``write`` raises. Without ``overwrite``
    the file is moved into place only if nothing appeared at ``path`` in the
    meantime (exclusive creation). Errors of the file system name ``path``,
    not the temporary file.
    """
    path = checked_output(path, overwrite=overwrite)
    remove_stale_temporaries(path)
    tmp = path.with_name(temporary_name(path, suffix=path.suffix if suffix is None else suffix))
    try:
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _FILE_MODE))
        except OSError as err:
            raise _user_error(path, err) from err
        try:
            write(tmp)
        except OSError as err:
            if err.filename not in (None, str(tmp), tmp):
                raise
            raise _user_error(path, err) from err
        try:
            if overwrite:
                _replace(tmp, path)
            else:
                _place_new(tmp, path)
        except FileExistsError as err:
            raise InvalidInputError(
                f"{path} appeared while it was being written (another run writing it?); "
                "it was left as it is"
            ) from err
        except OSError as err:
            raise _user_error(path, err) from err
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return path


@contextlib.contextmanager
def atomic_directory(  # noqa: C901 (each step of the swap has its rollback)
    path: PathLike,
    *,
    overwrite: bool = False,
    owned: Callable[[str], bool] | None = None,
    what: str = "drake_collab",
) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path``.

    With ``overwrite`` an existing folder at ``path`` is replaced only once the
    new one is complete, and only if everything in it is ours: each entry's
    name must satisfy ``owned`` (the names this writer makes); a folder that
    holds anything else is refused, naming it, because replacing the folder
    would delete it. On an error the temporary folder is removed and ``path``
    is left as it was. ``what`` names the writer in messages.
    """
    path = Path(os.path.abspath(path))
    if path.is_symlink() and path.is_dir():
        path = path.resolve()
    if path == path.parent:
        raise InvalidInputError(f"{path}: a file system's root cannot be written as a folder")
    _check_parents(path)
    exists = os.path.lexists(path)
    if exists and not path.is_dir():
        raise InvalidInputError(f"{path} is a file, not a folder")
    if exists and any(path.iterdir()):
        if not overwrite:
            raise InvalidInputError(f"{path} exists and is not empty; pass overwrite=True")
        foreign = sorted(p.name for p in path.iterdir() if owned is None or not owned(p.name))
        if foreign:
            shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5
                                              else "")  # fmt: skip
            raise InvalidInputError(
                f"{path} holds {shown}, which {what} did not write: replacing the folder would "
                "delete it; move it away or choose another folder"
            )
        cwd = Path(os.path.abspath(os.getcwd()))
        if cwd == path or path in cwd.parents:
            raise InvalidInputError(
                f"{path} is (or holds) the current working folder: it cannot be replaced; "
                "save from another folder or choose another path"
            )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidInputError(f"{path}: cannot create its folder ({err.strerror})") from err
    _writable_folder(path.parent, path)
    remove_stale_temporaries(path)
    tmp = path.with_name(temporary_name(path))
    try:
        os.mkdir(tmp, _FOLDER_MODE)
    except OSError as err:
        raise _user_error(path, err) from err
    try:
        yield tmp
        if os.path.lexists(path):
            old = path.with_name(temporary_name(path, kind="old"))
            try:
                os.mkdir(old, _FOLDER_MODE)
            except OSError as err:
                raise _user_error(path, err) from err
            try:
                try:
                    os.rename(path, old / path.name)
                except OSError as err:
                    raise _user_error(path, err) from err
                try:
                    os.rename(tmp, path)
                except OSError as err:
                    os.rename(old / path.name, path)  # the previous folder goes back
                    raise _user_error(path, err) from err
            finally:
                # The previous folder is deleted only once something is at path again
                # (else a later run moves it back: remove_stale_temporaries).
                if os.path.lexists(path):
                    shutil.rmtree(old, ignore_errors=True)
        else:
            try:
                os.rename(tmp, path)
            except OSError as err:
                raise InvalidInputError(
                    f"{path} appeared while it was being written ({err.strerror}); "
                    "it was left as it is"
                ) from err
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------- output sets
@contextlib.contextmanager
def _folder_lock(folder: Path) -> Iterator[None]:
    """An exclusive advisory lock on ``folder`` (best effort: none where flock is missing)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass
        yield
    finally:
        os.close(fd)  # (closing releases the lock)


class OutputSet:
    """The files one command writes, checked before any work and placed as one unit.

    Use::

        outputs = OutputSet([result, joints_csv], overwrite=False, inputs=[demo])
        with outputs:                       # staging folder made beside the targets
            ...                             # the long work
            save(outputs.staged(result))    # each file written into the staging folder
        # leaving the block without an error moves every staged file into place

    The constructor refuses (:class:`InvalidInputError`) before any work: a
    target that is not a regular file, a target that is one of ``inputs``
    (same file, or the same resolved path), two targets that are one file,
    and a target that exists but may not be replaced. Entering makes the
    staging folder (so an unwritable folder is found now, named by the target)
    and removes our stale temporaries for these targets. At the end, under an
    advisory lock on the folder (so that two runs of the same command place
    their sets one after the other, never interleaved), a target that may not
    be replaced but appeared meanwhile stops the whole set: nothing is placed
    and the error says so. New files are placed by exclusive creation (a hard
    link), replaced ones by ``os.replace`` keeping their mode; a failure half
    way puts back what was there. A target that may be replaced but was not
    produced this time is removed (it would be stale beside the others);
    :attr:`removed` lists them.

    Args:
        targets: the paths to write (a symbolic link to a file is written through).
        overwrite: True (every target may be replaced), False (none), or the
            targets that may be (e.g. those a previous run listed in its
            manifest).
        inputs: paths the command reads (None entries are ignored).
        label: the name the staging folder is made for (default: the first target's).
        hint: what to do about an existing target (ends the "exists" error).
    """

    def __init__(
        self,
        targets: Iterable[PathLike],
        *,
        overwrite: bool | Iterable[PathLike] = False,
        inputs: Iterable[PathLike | None] = (),
        label: str | None = None,
        hint: str = "pass overwrite=True to replace it",
    ) -> None:
        given = [Path(t) for t in targets]
        if not given:
            raise InvalidInputError("an output set needs at least one target")
        if isinstance(overwrite, bool):
            replaceable = {os.path.abspath(t) for t in given} if overwrite else set()
        else:
            replaceable = {os.path.abspath(t) for t in overwrite}
        sources = [Path(p) for p in inputs if p is not None]
        self.targets: list[Path] = []
        self._replaceable: set[Path] = set()
        self._by_given: dict[str, Path] = {}
        seen: dict[str, Path] = {}
        for target in given:
            for source in sources:
                if (
                    os.path.lexists(target)
                    and os.path.exists(source)
                    and _same_file(target, source)
                ):
                    raise InvalidInputError(
                        f"{target} is one of the inputs ({source}): writing it would destroy "
                        "that input; choose another output path"
                    )
            checked = checked_output(target, overwrite=True)
            key = os.path.realpath(checked)
            if key in seen:
                raise InvalidInputError(f"{target} and {seen[key]} are one file among the outputs")
            seen[key] = target
            may_replace = os.path.abspath(target) in replaceable
            if not may_replace and os.path.lexists(checked):
                raise InvalidInputError(f"{target} exists; {hint}")
            self.targets.append(checked)
            self._by_given[os.path.abspath(target)] = checked
            self._by_given[os.path.abspath(checked)] = checked
            if may_replace:
                self._replaceable.add(checked)
        self.folders: list[Path] = list(dict.fromkeys(t.parent for t in self.targets))
        self._label = label or self.targets[0].name
        self._stages: dict[Path, Path] = {}
        self.removed: list[Path] = []

    # -- the staging folders
    @property
    def stage(self) -> Path:
        """The staging folder, when every target is in one folder (inside the ``with`` block)."""
        if len(self._stages) != 1:
            raise RuntimeError("OutputSet.stage: not inside the with block, or several folders")
        return next(iter(self._stages.values()))

    def staged(self, target: PathLike) -> Path:
        """Where to write ``target`` (one of the targets) inside the ``with`` block."""
        checked = self._by_given.get(os.path.abspath(target))
        if checked is None:
            raise KeyError(f"{target} is not one of the outputs {[str(t) for t in self.targets]}")
        if checked.parent not in self._stages:
            raise RuntimeError("OutputSet.staged: only inside the with block")
        return self._stages[checked.parent] / checked.name

    def __enter__(self) -> OutputSet:
        try:
            for folder in self.folders:
                names = {self._label, *(t.name for t in self.targets if t.parent == folder)}
                for name in names:
                    remove_stale_temporaries(folder / name)
                stage = folder / temporary_name(self._label)
                try:
                    os.mkdir(stage, _FOLDER_MODE)
                except OSError as err:
                    first = next(t for t in self.targets if t.parent == folder)
                    raise InvalidInputError(
                        f"{first}: cannot write into {folder} ({err.strerror})"
                    ) from err
                self._stages[folder] = stage
        except BaseException:
            self._clean()
            raise
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        try:
            if kind is None:
                self._commit()
        finally:
            self._clean()

    def _clean(self) -> None:
        for stage in self._stages.values():
            shutil.rmtree(stage, ignore_errors=True)
        self._stages = {}

    # -- placing
    def _commit(self) -> None:
        produced = [t for t in self.targets if os.path.lexists(self.staged(t))]
        with contextlib.ExitStack() as locks:
            for folder in sorted(self.folders):
                locks.enter_context(_folder_lock(folder))
            appeared = [t for t in self.targets
                        if t not in self._replaceable and os.path.lexists(t)]  # fmt: skip
            if appeared:
                raise InvalidInputError(
                    f"{appeared[0]} appeared while this command ran (another run writing the "
                    "same outputs?); none of this run's outputs were written"
                )
            # (target, what was there kept aside or None, whether the target is new)
            undo: list[tuple[Path, Path | None, bool]] = []
            try:
                for target in produced:
                    source = self.staged(target)
                    if target in self._replaceable and os.path.lexists(target):
                        backup: Path | None = source.with_name(".previous-" + target.name)
                        try:
                            os.link(target, backup)  # type: ignore[arg-type]
                        except OSError:
                            backup = None
                        _replace(source, target)
                        undo.append((target, backup, False))
                    else:
                        _place_new(source, target)
                        undo.append((target, None, True))
                for target in self.targets:
                    if target in produced or target not in self._replaceable:
                        continue
                    if os.path.isfile(target) and not os.path.islink(target):
                        backup = self.staged(target).with_name(".previous-" + target.name)
                        os.rename(target, backup)
                        undo.append((target, backup, False))
                        self.removed.append(target)
            except BaseException as err:
                for target, kept, new in reversed(undo):
                    with contextlib.suppress(OSError):
                        if kept is not None:
                            os.replace(kept, target)
                        elif new:
                            os.unlink(target)
                self.removed = []
                if isinstance(err, FileExistsError):
                    raise InvalidInputError(
                        f"{err.filename or 'an output'} appeared while this command ran "
                        "(another run writing the same outputs?); none of this run's outputs "
                        "were written"
                    ) from err
                if isinstance(err, OSError):
                    raise _user_error(Path(err.filename or self.targets[0]), err) from err
                raise
