"""Output folders: one writer at a time, and only the files adcosim wrote are its to replace.

Every folder adcosim writes into (``--out`` of every command, a study's case folders, the FMU
folder, ``--osp``) goes through this module (docs/CONVENTIONS.md, "Files"):

- **Ownership by record, not by name.** ``.adcosim-files`` in the folder lists the files adcosim
  wrote there, one line each, appended (``O_APPEND``: safe between the processes of one
  command): ``name<TAB>-`` when a name is claimed (before the file is written) and
  ``name<TAB>size:mtime_ns`` once it is written. A file may be replaced or deleted only
  if it is absent or recorded, and, where its identity is recorded, still has that identity (a
  file the user edited or put in its place since is theirs). :func:`claim` is called by the one
  atomic writer (:func:`orchestration.outputs.results.atomic_write`) and the streaming CSV
  writer before they write; :func:`remove` is the one way a file is deleted.
- **Refuse before writing.** :func:`check_names` lists the files under the names a command
  would write that are not adcosim's, so a command refuses (one line naming them, exit 2)
  before anything is written. ``--force`` (:func:`set_force`) takes them over, but only once
  the command writes: :func:`check_names` (and :func:`check_own_folder`, for a folder of an
  older adcosim) only remembers them, in this process, with their identity at the check.
  Such a file counts as adcosim's (:func:`owned`: it may be replaced or removed) while it
  keeps that identity; the take-over is written into the folder's manifest with the first
  line the command appends there, and forgotten when the command ends (:func:`set_force`).
  A command refused by a later check has written nothing, its manifests included.
  :func:`adopt` takes files over at once, for callers past every check.
- **Never a source tree by accident.** :func:`check_folder` refuses a git work tree's root, any
  folder inside ``.git``, and the project's own source folders.
- **Never through a link, never blocked.** Every file adcosim opens in a folder it writes (its
  lock, its record, results, tables, logs) is opened by :func:`open_file`: without following a
  symbolic link (``O_NOFOLLOW``) and without blocking (``O_NONBLOCK``: a FIFO does not hang the
  command); anything but a regular file is refused in one line naming it (:class:`UnsafeFileError`,
  whatever ``--force`` says). The folders between a locked folder and a file adcosim writes
  below it (``cases/run1-pd/``) are adcosim's: :func:`make_folders` creates them one by one and
  refuses a link or a non-folder among them, so nothing is written into a folder a link points to.
- **One writer.** :class:`FolderLock` holds an exclusive ``flock`` on ``.adcosim-lock`` for the
  whole command; a second command on the folder is refused at once, naming the process that
  holds it. The kernel drops the lock of a process that died, however it died; a lock file left
  by a process that died is taken over with one line saying so (also when the process's own
  descendants of an older adcosim still hold it: the holder it names, on this host, is gone).
  The lock is not inherited by a forked worker (its descriptor is closed in every child). The
  lock file (and the folder, if the command created it and left it empty) is removed when the
  command ends.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import socket
import stat
import sys
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: no locks (Windows)
    fcntl = None

from ..errors import ScenarioError

__all__ = ["MANIFEST", "LOCK", "ForeignFileError", "FolderBusyError", "UnsafeFileError", "FolderLock", "claim",
           "record", "owned", "remove", "check_names", "check_folder", "adopt", "set_force", "appending",
           "claim_created", "check_own_folder", "open_file", "make_folders", "source_root", "temporary_folder",
           "remove_stale_temporaries"]

MANIFEST = ".adcosim-files"
LOCK = ".adcosim-lock"
_OWN = frozenset((MANIFEST, LOCK))
_SOURCE_FOLDERS = ("orchestration", "fmu_src", "fmu_shell", "plant_fmu", "controller_fmu", "tests", "docs", "tools",
                   "benchmarks", "examples")


class ForeignFileError(ScenarioError):
    """A file adcosim would write already exists and is not adcosim's."""


class FolderBusyError(ScenarioError):
    """Another command holds the folder."""


class UnsafeFileError(ScenarioError):
    """A name adcosim writes is a symbolic link, a FIFO or another non-regular file (or a folder
    on the way to it is a link): refused, never written through."""


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device"), (stat.S_ISDIR, "a folder"),
                       (stat.S_ISREG, "a file")):
        if test(mode):
            return name
    return "a file of another kind"


def _unsafe(path, kind: str, expected: str = "a regular file") -> UnsafeFileError:
    return UnsafeFileError(str(path), "", f"is {kind}, not {expected}: refused, nothing read or written through it "
                           "(adcosim writes only regular files and folders of its own; move it away)")


def open_file(path, flags: int = os.O_RDONLY, mode: int = 0o644) -> int:
    """Open ``path`` (a descriptor) without following a symbolic link and without blocking (a
    FIFO), then check it is a regular file; the descriptor is blocking again and not inherited
    by a program a child runs.

    Raises
    ------
    UnsafeFileError
        ``path`` is a link, a FIFO or any other non-regular file: naming it.
    FileNotFoundError
        ``path`` is absent and ``flags`` do not create it.
    """
    extra = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags | extra, mode)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.EMLINK, errno.ENXIO, errno.EISDIR, errno.EWOULDBLOCK):
            try:
                kind = _kind(os.lstat(path).st_mode)
            except OSError:
                kind = "a file of another kind"
            raise _unsafe(path, kind) from None
        raise
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise _unsafe(path, _kind(st.st_mode))
    if fcntl is not None and extra & getattr(os, "O_NONBLOCK", 0):
        fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    return fd


_roots: dict[Path, int] = {}
"""The folders this process holds locked (absolute path -> count): the folders below them are
adcosim's (:func:`make_folders`)."""


def _root_of(folder: Path) -> Path | None:
    key = _key(folder)
    best = None
    for root in _roots:
        if (key == root or root in key.parents) and (best is None or len(root.parts) > len(best.parts)):
            best = root
    return best


def make_folders(folder) -> Path:
    """Create ``folder`` (and its missing parents); below a locked folder, each part one by one,
    each checked to be a real folder (not a link, not a file).

    Raises
    ------
    UnsafeFileError
        A part below the locked folder is a link or not a folder: naming it.
    """
    folder = Path(folder)
    root = _root_of(folder)
    if root is None:
        folder.mkdir(parents=True, exist_ok=True)
        return folder
    root.mkdir(parents=True, exist_ok=True)
    probe = root
    for part in _key(folder).relative_to(root).parts:
        probe = probe / part
        try:
            probe.mkdir()
        except FileExistsError:
            pass
        st = probe.lstat()
        if not stat.S_ISDIR(st.st_mode):
            raise _unsafe(probe, _kind(st.st_mode), "a folder")
    return folder


def _check_safe(path: Path) -> None:
    """Refuse ``path`` if it is present and not a regular file, or a folder between the locked
    folder and it is a link or not a folder."""
    try:
        st = path.lstat()
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise _unsafe(path, _kind(st.st_mode))
    root = _root_of(path.parent)
    if root is None:
        return
    probe = root
    for part in _key(path.parent).relative_to(root).parts:
        probe = probe / part
        try:
            mode = probe.lstat().st_mode
        except FileNotFoundError:
            return
        if not stat.S_ISDIR(mode):
            raise _unsafe(probe, _kind(mode), "a folder")


def _identity(st: os.stat_result) -> str:
    return f"{st.st_size}:{st.st_mtime_ns}"


_read: dict[Path, tuple[int, int, dict]] = {}  # folder -> (inode, bytes read, records)


def _records(folder: Path) -> dict[str, str]:
    """Name -> last record (``"-"`` or an identity) of the folder's manifest (read
    incrementally: only what was appended since the last read)."""
    try:
        fd = open_file(folder / MANIFEST, os.O_RDONLY)
    except (FileNotFoundError, NotADirectoryError):
        _read.pop(folder, None)
        return {}
    try:
        st = os.fstat(fd)
        inode, done, records = _read.get(folder, (st.st_ino, 0, {}))
        if inode != st.st_ino or st.st_size < done:
            inode, done, records = st.st_ino, 0, {}
        data = os.pread(fd, max(0, st.st_size - done), done) if st.st_size > done else b""
    finally:
        os.close(fd)
    end = data.rfind(b"\n") + 1  # a last line without its end is being written: read later
    records = dict(records)
    for line in data[:end].decode("utf-8", "replace").split("\n")[:-1]:
        name, _, what = line.partition("\t")
        if name and what:
            records[name] = what
    _read[folder] = (inode, done + end, records)
    return records


def _append(folder: Path, lines: list[str]) -> None:
    """Append ``lines`` to the folder's manifest, after the take-overs remembered for it."""
    if not lines:
        return
    if _taken:
        lines = [*_taken_lines(folder), *lines]
    fd = open_file(folder / MANIFEST, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, "".join(f"{line}\n" for line in lines).encode("utf-8"))
    finally:
        os.close(fd)


_force = [False]

_taken: dict[Path, dict[str, str]] = {}
"""Folder (absolute) -> name -> identity at the check, of the files this command may take over
(``--force``, a folder of an older adcosim): written into the manifest at the folder's first
append (:func:`_append`)."""


def _key(folder) -> Path:
    return Path(os.path.abspath(folder))


def _take_over(folder: Path, names) -> None:
    """Remember the files ``names`` in ``folder`` as taken over, with their identity now."""
    taken = _taken.setdefault(_key(folder), {})
    for name in names:
        try:
            taken[name] = _identity((folder / name).lstat())
        except FileNotFoundError:
            continue


def _taken_lines(folder: Path) -> list[str]:
    """The manifest lines of the files taken over in ``folder`` that still have the identity
    they had at the check (one replaced or removed since needs none), then forgotten."""
    lines = []
    for name, identity in _taken.pop(_key(folder), {}).items():
        try:
            if _identity((folder / name).lstat()) == identity:
                lines.append(f"{name}\t{identity}")
        except FileNotFoundError:
            continue
    return lines


def set_force(on: bool) -> bool:
    """``--force``: from now on, files adcosim did not write under the names it writes are
    taken over instead of refused; returns the previous setting. Called at a command's start
    and again at its end (to restore the previous setting): the take-overs remembered so far
    and not yet written (:func:`check_names`) are forgotten either way."""
    previous, _force[0] = _force[0], bool(on)
    _taken.clear()
    return previous


def owned(path, records: dict | None = None) -> bool:
    """True if ``path`` is absent, or adcosim wrote it (recorded in its folder's manifest with
    its current identity, or claimed and not yet written), or this command takes it over and
    it has not changed since (:func:`check_names` under ``--force``)."""
    path = Path(path)
    try:
        st = path.lstat()
    except FileNotFoundError:
        return True
    if path.name in _OWN or stat.S_ISDIR(st.st_mode):  # a folder is never replaced: the write fails
        return True
    what = (_records(path.parent) if records is None else records).get(path.name)
    if what is not None and (what == "-" or what == _identity(st)):
        return True
    return bool(_taken) and _taken.get(_key(path.parent), {}).get(path.name) == _identity(st)


def claim(path) -> None:
    """Claim ``path`` before writing it: refused if a file adcosim did not write is there
    (taken over under ``--force``, :func:`set_force`).

    Raises
    ------
    ForeignFileError
        Naming the file.
    """
    path = Path(path)
    folder = path.parent
    _check_safe(path)
    records = _records(folder)
    if not owned(path, records):
        if not _force[0]:
            raise ForeignFileError(str(path), "", "is a file adcosim did not write: refused, nothing replaced "
                                   "(move it away, or use --force to let adcosim replace it)")
    elif path.name in records:
        return
    make_folders(folder)
    _append(folder, [f"{path.name}\t-"])


def claim_created(path) -> None:
    """Record ``path``, a file adcosim has just created under a new, unique name (a temporary
    file of an atomic write), as claimed: a clean-up after a kill may remove it."""
    path = Path(path)
    _append(path.parent, [f"{path.name}\t-"])


def appending(path) -> None:
    """Before appending to ``path`` (adcosim's, :func:`claim`-ed): its identity will change, so
    it is recorded as claimed again (owned whatever its identity) until :func:`record`."""
    path = Path(path)
    claim(path)
    if _records(path.parent).get(path.name) != "-":
        _append(path.parent, [f"{path.name}\t-"])


def record(path) -> None:
    """Record ``path`` (just written) with its identity in its folder's manifest."""
    path = Path(path)
    try:
        _append(path.parent, [f"{path.name}\t{_identity(path.lstat())}"])
    except FileNotFoundError:
        pass


def remove(path) -> bool:
    """Delete ``path`` if adcosim wrote it; True if it was deleted."""
    path = Path(path)
    if not path.is_file() or path.is_symlink() or not owned(path):
        return False
    path.unlink()
    return True


def check_names(folder, names, option: str = "--out", force: bool | None = None) -> None:
    """Refuse (before anything is written) a folder holding files adcosim did not write under
    ``names``; with ``force`` (default: ``--force``, :func:`set_force`), take them over instead:
    remembered now, recorded at the command's first write into the folder (so a command
    refused by a later check changes no manifest).

    Raises
    ------
    ForeignFileError
        Naming up to five of them.
    """
    folder = Path(folder)
    for name in (MANIFEST, LOCK, *names):
        _check_safe(folder / name)
    if not folder.is_dir():
        return
    records = _records(folder)
    foreign = sorted(n for n in names if not owned(folder / n, records))
    if not foreign:
        return
    if _force[0] if force is None else force:
        _take_over(folder, foreign)
        return
    shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
    raise ForeignFileError(option, str(folder), f"holds files adcosim did not write under names it would write "
                           f"({shown}): refused, nothing written (move them away, or use --force to replace them)")


def adopt(folder, names) -> None:
    """Take the files ``names`` in ``folder`` over now: recorded as adcosim's in its manifest
    (for a caller past every check: a command's own input it was asked to continue, e.g. a
    resumed ``runs.csv`` or checkpoint)."""
    folder = Path(folder)
    lines = []
    for name in names:
        try:
            lines.append(f"{name}\t{_identity((folder / name).lstat())}")
        except FileNotFoundError:
            continue
    _append(folder, lines)


def check_own_folder(folder, option: str, legacy_marker: str, legacy_names=()) -> None:
    """Refuse a folder adcosim does not own: one that exists, is not empty, and holds no
    manifest. A folder with ``legacy_marker`` (written by adcosim before manifests) is taken
    over with ``legacy_names``, as :func:`check_names` does under ``--force``: recorded at the
    command's first write into it.

    Raises
    ------
    ScenarioError
    """
    folder = Path(folder)
    check_folder(folder, option)
    if not folder.is_dir() or (folder / MANIFEST).is_file():
        return
    if (folder / legacy_marker).is_file():
        _take_over(folder, [legacy_marker, *legacy_names])
        return
    if any(p.name not in _OWN and p.name != TEMPORARY_MARKER and not _is_temporary(p) for p in folder.iterdir()):
        raise ScenarioError(option, str(folder), "is a folder adcosim did not make and it is not empty: refused, "
                            "nothing written (give a new or empty folder)")


def source_root(folder) -> Path | None:
    """The adcosim checkout ``folder`` is in (the folder itself or one above it), found from the
    folders' own markers, wherever adcosim was imported from: a ``pyproject.toml`` naming the
    project ``adcosim``, or a git work tree holding adcosim's package
    (``orchestration/cli.py``); None if it is in none."""
    path = Path(os.path.abspath(folder))
    for candidate in (path, *path.parents):
        try:
            if (candidate / ".git").exists() and (candidate / "orchestration" / "cli.py").is_file():
                return candidate
            project = candidate / "pyproject.toml"
            if project.is_file() and _names_adcosim(project):
                return candidate
        except OSError:
            continue
    return None


def _names_adcosim(project: Path) -> bool:
    """True if ``project`` (a ``pyproject.toml``) names the project ``adcosim``."""
    import tomllib

    try:
        fd = open_file(project)
        with os.fdopen(fd, "rb") as stream:
            return tomllib.loads(stream.read(1 << 20).decode("utf-8", "replace")).get(
                "project", {}).get("name") == "adcosim"
    except (OSError, ValueError, AttributeError, ScenarioError):
        return False


def check_folder(folder, option: str = "--out") -> None:
    """Refuse a folder that is a git work tree's root, inside ``.git``, an adcosim checkout's
    root or one of its source folders (or inside one): :func:`source_root`, whether ``folder``
    is named as given or through the links it resolves to.

    Raises
    ------
    ScenarioError
    """
    path = Path(os.path.abspath(folder))
    longest = max((len(os.fsencode(part)) for part in path.parts), default=0)
    if longest > 255 or len(os.fsencode(str(path))) > 4000:
        raise ScenarioError(option, str(folder)[:80] + "...", "is too long a name (at most 255 bytes a part)")
    real = Path(os.path.realpath(folder))
    for candidate in (path, real):
        if ".git" in candidate.parts:
            raise ScenarioError(option, str(folder), "is inside a .git folder: refused")
        if (candidate / ".git").exists():
            raise ScenarioError(option, str(folder), "is the root of a git work tree: refused as an output folder "
                                "(give a sub-folder, e.g. results/...)")
        project = source_root(candidate)
        if project is None:
            continue
        if candidate == project:
            raise ScenarioError(option, str(folder), f"is the root of adcosim's checkout ({project}): refused as an "
                                "output folder (give a sub-folder, e.g. results/...)")
        for name in _SOURCE_FOLDERS:
            source = project / name
            if candidate == source or source in candidate.parents:
                raise ScenarioError(option, str(folder), f"is in adcosim's own sources ({source}): refused")


class FolderLock:
    """An exclusive lock on an output folder for one command (a context manager).

    Parameters
    ----------
    folder : path-like
        The output folder (created if missing; removed again at release if it was created
        here and is then empty).
    option : str
        The option that named it, for the refusal.
    wait : bool
        Wait for the holder instead of refusing (FMU builds: a second build waits, then finds
        the FMUs built).

    Raises
    ------
    FolderBusyError
        (on entry) Another process holds the folder: names it, exit 2.
    """

    def __init__(self, folder, option: str = "--out", wait: bool = False):
        self.folder = Path(folder)
        self.option = option
        self.wait = wait
        self._fd = None
        self._created: list[Path] = []

    def __enter__(self) -> "FolderLock":
        if fcntl is None:
            return self
        missing = []
        probe = self.folder
        while not os.path.lexists(probe) and probe != probe.parent:
            missing.append(probe)
            probe = probe.parent
        if self.folder.exists() and not self.folder.is_dir():
            raise ScenarioError(self.option, str(self.folder), "exists and is not a folder")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ScenarioError(self.option, str(self.folder), f"cannot be created ({exc.strerror or exc})") from None
        self._created = missing
        try:
            fd, left = self._lock(self.folder / LOCK)
        except BaseException:
            self._remove_created()
            raise
        if left:
            sys.stderr.write(f"adcosim: {self.folder}: took over the lock left by {left}, which ended without "
                             "releasing it\n")
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "command": ["adcosim", *sys.argv[1:]]}).encode())
        self._fd = fd
        _locks.append(self)
        root = _key(self.folder)
        _roots[root] = _roots.get(root, 0) + 1
        return self

    def _lock(self, path: Path) -> tuple[int, str]:
        """Lock ``path`` (opened by :func:`open_file`); the lock's descriptor and the holder a
        lock file left behind names ("" if none), refusing a live holder."""
        while True:
            fd = open_file(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX if self.wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder, gone = _holder(fd), _holder_gone(fd)
                os.close(fd)
                if gone:  # held by what a dead command left running (an older adcosim's workers)
                    _unlink_if_same(path, gone)
                    sys.stderr.write(f"adcosim: {self.folder}: took over the lock of {holder}, which is no longer "
                                     "running\n")
                    continue
                raise FolderBusyError(self.option, str(self.folder), f"is in use by {holder}: one command per folder; "
                                      "wait for it or give another folder") from None
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                left = _holder(fd) if os.fstat(fd).st_size else ""
                return fd, left
            os.close(fd)  # its holder removed it meanwhile: lock the new one

    def __exit__(self, *exc) -> None:
        self.release()

    def release(self) -> None:
        """Unlock; remove the lock file, and the folders created for it if they stayed empty."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        self._forget()
        try:
            os.unlink(self.folder / LOCK)  # while locked: a newcomer re-checks the inode
        except OSError:
            pass
        os.close(fd)
        self._remove_created()

    def _forget(self) -> None:
        if self in _locks:
            _locks.remove(self)
        root = _key(self.folder)
        if _roots.get(root, 0) > 1:
            _roots[root] -= 1
        else:
            _roots.pop(root, None)

    def _remove_created(self) -> None:
        for folder in self._created:
            try:
                folder.rmdir()  # only if empty
            except OSError:
                break
        self._created = []


_locks: list[FolderLock] = []
"""The locks this process holds: a forked child closes their descriptors (:func:`_drop_in_child`)."""


def _drop_in_child() -> None:
    """In a forked child (a worker): close the inherited lock descriptors, so that the lock is
    the parent's alone and goes with it, whatever the child does or however long it lives."""
    for lock in list(_locks):
        fd, lock._fd = lock._fd, None
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass
    _locks.clear()
    _roots.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_drop_in_child)


def _holder_gone(fd: int) -> int | None:
    """The inode of the lock file ``fd`` if the process it names ran on this host and no longer
    exists, else None."""
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}")
        pid = int(info["pid"])
        if info.get("host") != socket.gethostname() or pid <= 0:
            return None
        os.kill(pid, 0)
    except ProcessLookupError:
        return os.fstat(fd).st_ino
    except (ValueError, KeyError, TypeError, OSError):
        return None
    return None


def _unlink_if_same(path: Path, inode: int) -> None:
    try:
        if os.lstat(path).st_ino == inode:
            os.unlink(path)
    except OSError:
        pass


def _holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}")
        return f"process {int(info['pid'])} on {info.get('host', '?')} ({' '.join(map(str, info.get('command', [])))})"
    except (ValueError, KeyError, TypeError, OSError):
        return "another process"


# -- temporary folders ---------------------------------------------------------------------

TEMPORARY_MARKER = ".adcosim-temporary"
"""The file in each temporary folder adcosim makes (:func:`temporary_folder`): the process that
made it (``{"pid", "host"}``), so that the next command that makes one there removes it should
its maker have been killed."""


@contextlib.contextmanager
def temporary_folder(prefix: str, parent=None):
    """A new temporary folder (``prefix`` + random, in ``parent`` or the system's temporary
    folder), recorded as adcosim's (:data:`TEMPORARY_MARKER`) and removed at the end; first,
    those a killed command left there (:func:`remove_stale_temporaries`) are removed."""
    remove_stale_temporaries(prefix[:1] if prefix.startswith(".") else prefix.split("-")[0] + "-", parent)
    path = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    try:
        fd = os.open(path / TEMPORARY_MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        with os.fdopen(fd, "w") as stream:
            stream.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname()}))
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _is_temporary(path: Path) -> bool:
    """True for a temporary folder adcosim made (:func:`temporary_folder`), not a link."""
    return path.is_dir() and not path.is_symlink() and (path / TEMPORARY_MARKER).is_file()


def remove_stale_temporaries(start: str, parent=None) -> list[Path]:
    """Remove the temporary folders (names beginning with ``start``, in ``parent`` or the system's
    temporary folder) that adcosim made (:data:`TEMPORARY_MARKER`, owned by you) in a process of
    this host that no longer runs; the folders removed."""
    parent = Path(tempfile.gettempdir() if parent is None else parent)
    removed = []
    try:
        entries = [e for e in os.scandir(parent) if e.name.startswith(start)]
    except OSError:
        return removed
    for entry in entries:
        try:
            if not entry.is_dir(follow_symlinks=False) or entry.stat(follow_symlinks=False).st_uid != os.geteuid():
                continue
            fd = open_file(Path(entry.path) / TEMPORARY_MARKER)
            with os.fdopen(fd, "rb") as stream:
                info = json.loads(stream.read(4096) or b"{}")
            if info.get("host") != socket.gethostname() or _alive(int(info["pid"])):
                continue
        except (OSError, ValueError, KeyError, TypeError, ScenarioError):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        removed.append(Path(entry.path))
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return pid > 0
