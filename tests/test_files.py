"""Writing files (drake_collab._files): only regular files, umask modes, own temporaries, units."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from drake_collab._files import (
    OutputSet,
    atomic_directory,
    atomic_write,
    checked_output,
    remove_stale_temporaries,
    temporary_name,
)
from drake_collab.exceptions import InvalidInputError


def text(value):
    return lambda tmp: tmp.write_text(value)


def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def stale_name(target: str, pid: int, kind: str = "tmp", suffix: str = "") -> str:
    """A temporary name as a process ``pid`` of this machine would have made it."""
    mine = temporary_name(target, kind=kind, suffix=suffix)
    return mine.replace(f"-{kind}-{os.getpid()}-", f"-{kind}-{pid}-")


@pytest.fixture()
def umask_027():
    old = os.umask(0o027)
    yield
    os.umask(old)


# ------------------------------------------------------------------ only regular files
def test_a_fifo_a_device_a_socket_and_a_dangling_link_are_refused_by_name(tmp_path):
    import socket

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    sock_path = tmp_path / "sock"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    dangling = tmp_path / "link"
    dangling.symlink_to(tmp_path / "nowhere")
    try:
        cases = [(fifo, "named pipe"), ("/dev/null", "character device"), (sock_path, "socket"),
                 (dangling, "symbolic link to nothing")]  # fmt: skip
        for path, kind in cases:
            with pytest.raises(InvalidInputError, match=kind) as info:
                atomic_write(path, text("x"), overwrite=True)
            assert str(path) in str(info.value)
            with pytest.raises(InvalidInputError, match=kind):
                OutputSet([path], overwrite=True)
    finally:
        sock.close()
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and stat.S_ISSOCK(os.lstat(sock_path).st_mode)
    assert stat.S_ISCHR(os.lstat("/dev/null").st_mode) and dangling.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "pipe", "sock"]


def test_a_link_to_a_file_is_written_through_and_stays_a_link(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    atomic_write(link, text("new"), overwrite=True)
    assert link.is_symlink() and real.read_text() == "new"


def test_a_parent_that_is_a_file_or_an_unwritable_folder_is_named_up_front(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInputError, match="is a file, not a folder"):
        checked_output(tmp_path / "file" / "r.npz")
    with pytest.raises(InvalidInputError, match="is a file, not a folder"):
        with atomic_directory(tmp_path / "file" / "m"):
            pass
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        try:
            with pytest.raises(InvalidInputError, match="cannot write into") as info:
                OutputSet([locked / "r.npz"])
            assert str(locked / "r.npz") in str(info.value)
        finally:
            locked.chmod(0o700)


# ------------------------------------------------------------------ modes
def test_new_files_and_folders_get_the_umask_mode_replaced_files_keep_theirs(tmp_path, umask_027):
    new = atomic_write(tmp_path / "new.txt", text("x"))
    assert stat.S_IMODE(new.stat().st_mode) == 0o640
    with OutputSet([tmp_path / "a.csv"]) as outputs:
        outputs.staged(tmp_path / "a.csv").write_text("a")
    assert stat.S_IMODE((tmp_path / "a.csv").stat().st_mode) == 0o640
    with atomic_directory(tmp_path / "folder") as folder:
        (folder / "f").write_text("x")
    assert stat.S_IMODE((tmp_path / "folder").stat().st_mode) == 0o750
    new.chmod(0o600)
    atomic_write(new, text("y"), overwrite=True)
    assert stat.S_IMODE(new.stat().st_mode) == 0o600 and new.read_text() == "y"


# ------------------------------------------------------------------ temporaries
def test_temporaries_name_their_target_and_owner(tmp_path):
    seen = []
    atomic_write(tmp_path / "r.npz", lambda tmp: seen.append(tmp.name) or tmp.write_text("x"))
    (name,) = seen
    assert name.startswith(".r.npz.drake_collab-tmp-") and name.endswith(".npz")
    assert f"-{os.getpid()}-" in name


def test_a_later_write_removes_only_its_targets_stale_temporaries(tmp_path):
    dead = dead_pid()
    stale_file = tmp_path / stale_name("r.npz", dead, suffix=".npz")
    stale_file.write_text("half a result")
    stale_folder = tmp_path / stale_name("r.npz", dead)
    stale_folder.mkdir()
    (stale_folder / "r_joints.csv").write_text("half")
    live = tmp_path / stale_name("r.npz", os.getppid(), suffix=".npz")  # a live owner
    live.write_text("being written")
    other = tmp_path / stale_name("other.npz", dead, suffix=".npz")  # another target
    other.write_text("x")
    mine = tmp_path / ".r.npz.notes"  # a user's dot-file
    mine.write_text("mine")
    atomic_write(tmp_path / "r.npz", text("result"))
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([live.name, other.name, mine.name, "r.npz"])


def test_a_killed_folder_swap_gives_the_folder_back(tmp_path):
    target = tmp_path / "takes"
    old = tmp_path / stale_name("takes", dead_pid(), kind="old")
    (old / "takes").mkdir(parents=True)
    (old / "takes" / "take_000.npz").write_text("the user's previous result")
    removed = remove_stale_temporaries(target)
    assert removed == [old] and not old.exists()
    assert (target / "take_000.npz").read_text() == "the user's previous result"


def test_a_killed_writer_in_a_subprocess_leaves_a_temporary_the_next_write_removes(tmp_path):
    target = tmp_path / "r.txt"
    code = (
        "import os, sys\n"
        "from drake_collab._files import atomic_write\n"
        "def write(tmp):\n"
        "    tmp.write_text('half')\n"
        "    os.kill(os.getpid(), 9)\n"
        f"atomic_write({str(target)!r}, write)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", code], env=env, check=False)
    (left,) = tmp_path.iterdir()
    assert left.name.startswith(".r.txt.drake_collab-tmp-")
    atomic_write(target, text("whole"))
    assert [p.name for p in tmp_path.iterdir()] == ["r.txt"] and target.read_text() == "whole"


# ------------------------------------------------------------------ folders
def test_replacing_a_folder_refuses_one_that_holds_files_we_did_not_write(tmp_path):
    folder = tmp_path / "m"
    folder.mkdir()
    (folder / "take_000.npz").write_text("old")
    (folder / "notes.txt").write_text("mine")
    owned = lambda name: name.startswith("take_")  # noqa: E731
    with pytest.raises(InvalidInputError, match="notes.txt"):
        with atomic_directory(folder, overwrite=True, owned=owned):
            raise AssertionError("not reached")
    assert (folder / "notes.txt").read_text() == "mine"
    (folder / "notes.txt").unlink()
    with atomic_directory(folder, overwrite=True, owned=owned) as tmp:
        (tmp / "take_000.npz").write_text("new")
    assert (folder / "take_000.npz").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]


def test_the_current_folder_is_never_swapped_away(tmp_path, monkeypatch):
    folder = tmp_path / "m"
    folder.mkdir()
    (folder / "take_000.npz").write_text("old")
    monkeypatch.chdir(folder)
    with pytest.raises(InvalidInputError, match="current working folder"):
        with atomic_directory(".", overwrite=True, owned=lambda name: True):
            pass
    assert (folder / "take_000.npz").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]  # no '..old.XXXX' left


# ------------------------------------------------------------------ output sets
def test_an_output_set_refuses_an_input_and_an_existing_output_before_any_work(tmp_path):
    demo = tmp_path / "r_joints.csv"
    demo.write_text("the demonstration")
    targets = [tmp_path / "r.npz", demo]
    with pytest.raises(InvalidInputError, match="is one of the inputs"):
        OutputSet(targets, overwrite=True, inputs=[demo])
    with pytest.raises(InvalidInputError, match="r_joints.csv exists; pass --overwrite"):
        OutputSet(targets, inputs=[tmp_path / "other.csv"], hint="pass --overwrite")
    assert demo.read_text() == "the demonstration"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r_joints.csv"]


def test_an_output_set_is_placed_whole_or_not_at_all(tmp_path):
    a, b = tmp_path / "r.npz", tmp_path / "r.csv"
    first, second = OutputSet([a, b]), OutputSet([a, b])  # two runs, both checked at the start
    with first:
        first.staged(a).write_text("first")
        first.staged(b).write_text("first")
    with pytest.raises(InvalidInputError, match="appeared while this command ran"):
        with second:
            second.staged(a).write_text("second")
            second.staged(b).write_text("second")
    assert a.read_text() == b.read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.npz"]


def test_an_error_in_the_work_places_nothing_and_leaves_no_staging_folder(tmp_path):
    a = tmp_path / "r.npz"
    with pytest.raises(RuntimeError, match="search failed"):
        with OutputSet([a]) as outputs:
            outputs.staged(a).write_text("half")
            raise RuntimeError("search failed")
    assert list(tmp_path.iterdir()) == []


def test_with_overwrite_an_output_not_produced_this_time_is_removed_not_left_stale(tmp_path):
    a, b = tmp_path / "r.npz", tmp_path / "r_retimed.csv"
    a.write_text("old")
    b.write_text("old, from an earlier run")
    with OutputSet([a, b], overwrite=True) as outputs:
        outputs.staged(a).write_text("new")
    assert a.read_text() == "new" and not b.exists() and outputs.removed == [b]


def test_a_failure_while_placing_puts_back_what_was_there(tmp_path, monkeypatch):
    import drake_collab._files as files

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    outputs = OutputSet([a, b], overwrite=True)
    calls = []
    real = files._place_new

    def failing(source, target):
        calls.append(target)
        raise OSError(28, "No space left on device", str(target))

    monkeypatch.setattr(files, "_place_new", failing)
    with pytest.raises(InvalidInputError, match="No space left"):
        with outputs:
            outputs.staged(a).write_text("new a")
            outputs.staged(b).write_text("new b")
    monkeypatch.setattr(files, "_place_new", real)
    assert calls == [b] and a.read_text() == "old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
