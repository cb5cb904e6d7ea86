"""FMU extractions, once per FMU content: a cache keyed by the FMU file's SHA-256.

Every :class:`orchestration.cosim.fmi.FmuSlave` used to unzip its FMU into a fresh temporary folder
and delete it on close; the FMU's bundled Python was then compiled from source on every run
(about 0.4 s of a 0.7 s start-up). Now an FMU is extracted once into
``<cache>/<sha256>/`` and every instance of any process with the same FMU content uses that
folder, its bundled Python compiled once at extraction (``__pycache__``, written even under
``PYTHONDONTWRITEBYTECODE``). ``<cache>`` is ``$ADCOSIM_CACHE``, else
``$XDG_CACHE_HOME/adcosim/fmus``, else ``~/.cache/adcosim/fmus``; where it cannot be created,
an instance falls back to a private temporary extraction, deleted on release as before. No
extraction lives in the temporary folder otherwise.

Safety between processes (``fcntl`` advisory locks on ``<sha256>.lock``):

- a user holds a *shared* lock for as long as it uses the entry (from before the entry is
  looked at until its instance is freed); the entry is created by extracting into a hidden
  folder beside it and renaming it into place (atomic: an entry that exists is complete);
- the clean-up (:func:`prune`, run after each new extraction) keeps the :data:`KEEP` most
  recently used entries and deletes an older one only under an *exclusive*, non-blocking lock:
  an entry in use by any process is never deleted. The lock file is unlinked with its entry
  while the exclusive lock is held; a user checks, after locking, that the file it locked is
  still the one at that path (else it retries), so it cannot hold a lock on a deleted file.

Trust (an entry is code that runs as you, so it is used only if it is verifiably what the FMU
holds; see :func:`verify`):

- the cache folder must be owned by you and writable by no one else, else every FMU gets a
  private extraction (recorded in ``run.json``);
- at extraction, every extracted file's SHA-256 (and the bytecode compiled then) is recorded in
  ``<sha256>.json`` beside the entry, with each file's and folder's identity (inode, size,
  modification and change times); the entry's folders are made read-only;
- at use, each recorded path is ``lstat``-ed (about 0.2 ms for an adcosim FMU): a regular file
  or folder owned by you, writable by no one else, with the recorded identity. Any write to a
  file or a folder changes its change time, which no user can set back, so an edited, added or
  removed file shows; the content is then hashed again: an entry that still matches is used
  (its identities re-recorded, e.g. after a copy of the cache), any other is set aside and
  extracted again. An entry owned by another user is never used: a private extraction instead.
- entries are written (extracted, repaired) under an exclusive lock of the cache folder, and
  read under the entry's shared lock.

The archive is checked against :class:`orchestration.cosim.archives.ArchiveLimits` before and
while it is extracted.
"""

from __future__ import annotations

import compileall
import hashlib
import json
import os
import shutil
import stat
import tempfile
import time
import zipfile
from pathlib import Path

from .archives import extract as _extract_archive
from ..outputs.folder import UnsafeFileError, open_file
from ..outputs.results import atomic_write_text

try:
    import fcntl
except ImportError:  # not POSIX (Windows): no shared cache, private extractions as before
    fcntl = None

__all__ = ["Extraction", "acquire", "cache_dir", "fmu_digest", "prune", "verify", "use_of", "KEEP"]

KEEP = 32
"""Entries kept by :func:`prune` (the most recently used); an entry in use is never deleted."""

_STALE_PARTIAL_S = 3600.0
"""Hidden partial extractions older than this (a process killed while unzipping) are removed."""

_MANIFEST_FORMAT = 1

_digests: dict[tuple, str] = {}
_uses: dict[str, dict] = {}


def cache_dir() -> Path:
    """The cache folder: ``$ADCOSIM_CACHE``, ``$XDG_CACHE_HOME/adcosim/fmus`` or
    ``~/.cache/adcosim/fmus``."""
    env = os.environ.get("ADCOSIM_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base, "adcosim", "fmus")


def fmu_digest(path) -> str:
    """SHA-256 of the FMU file (hex), memoised per path, size and modification time."""
    st = os.stat(path)
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
    digest = _digests.get(key)
    if digest is None:
        with open(path, "rb") as f:
            digest = _digests[key] = hashlib.file_digest(f, "sha256").hexdigest()
    return digest


class Extraction:
    """One use of an extraction: ``directory`` stays until :meth:`release`.

    Attributes
    ----------
    directory : str
        The extracted FMU (``modelDescription.xml``, ``binaries/``, ``resources/``).
    cached : bool
        True for a cache entry (shared, kept), False for a private temporary extraction
        (deleted by :meth:`release`).
    how : str
        What was used: ``"cache entry, verified"``, ``"extracted into the cache"``,
        ``"extracted again into the cache: <why>"`` or ``"private extraction: <why>"``.
    """

    def __init__(self, directory: str, lock_fd: int | None, how: str = ""):
        self.directory = directory
        self.cached = lock_fd is not None
        self.how = how
        self._fd = lock_fd

    def release(self) -> None:
        """End this use: unlock the cache entry, or delete the private extraction."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # drops the shared lock
        elif self.directory and not self.cached:
            _remove_tree(self.directory)
            self.directory = ""


def _lock(path: Path, mode: int) -> int | None:
    """Open and lock ``path``; None when non-blocking and busy. Retries until the locked file
    is the one at ``path`` (a pruner may have unlinked it meanwhile)."""
    while True:
        fd = open_file(path, os.O_RDWR | os.O_CREAT, 0o644)  # never a link, never blocked (a FIFO)
        try:
            fcntl.flock(fd, mode)
        except BlockingIOError:
            os.close(fd)
            return None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def acquire(path) -> Extraction:
    """The extraction of the FMU file ``path`` (str or pathlib.Path), from the cache (extracted
    there on first use).

    Returns
    -------
    Extraction
        Call :meth:`Extraction.release` when the instance using it is freed.

    Raises
    ------
    orchestration.errors.ScenarioError
        The archive exceeds its size limits.
    """
    digest = fmu_digest(path)
    use = _acquire(path, digest)
    _uses[digest] = {"directory": use.directory, "cached": use.cached, "how": use.how}
    return use


def use_of(digest: str) -> dict | None:
    """How this process last extracted the FMU of SHA-256 ``digest`` (for ``run.json``):
    ``{"directory", "cached", "how"}``, None if it did not."""
    return _uses.get(digest)


def _acquire(path, digest: str) -> Extraction:
    root = cache_dir()
    if fcntl is None:
        return _private(path, "no file locks on this platform")
    try:
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
        distrust = _distrust(root.stat(), f"the cache folder {root}")
        if distrust:
            return _private(path, distrust)
        fd = _lock(root / f"{digest}.lock", fcntl.LOCK_SH)
    except OSError as exc:  # no writable cache: a private extraction, as before the cache
        return _private(path, f"no usable cache folder {root} ({exc.strerror or exc})")
    entry = root / digest
    try:
        problem = verify(entry, digest)
        how = "cache entry, verified"
        if problem is not None:
            foreign = _foreign(entry)
            if foreign:
                os.close(fd)
                return _private(path, foreign)
            how = _write_entry(path, root, entry, digest, problem)
        os.utime(root / f"{digest}.lock")  # last use, for prune's order
    except BaseException:
        os.close(fd)
        raise
    return Extraction(str(entry), fd, how)


def _private(path, why: str) -> Extraction:
    return Extraction(_extract_private(path), None, f"private extraction: {why}")


def _distrust(st: os.stat_result, what: str) -> str | None:
    """Why a file or folder with this status is not to be trusted, or None."""
    if st.st_uid != os.geteuid():
        return f"{what} is owned by user {st.st_uid}, not by you"
    if st.st_mode & 0o022:
        return f"{what} is writable by others (mode {stat.filemode(st.st_mode)})"
    return None


def _foreign(entry: Path) -> str | None:
    try:
        st = entry.lstat()
    except FileNotFoundError:
        return None
    return None if st.st_uid == os.geteuid() else f"the cache entry {entry} is owned by user {st.st_uid}, not by you"


def _write_entry(path, root: Path, entry: Path, digest: str, problem: str) -> str:
    """Extract (or extract again) under the cache folder's exclusive lock; how it went."""
    wfd = os.open(root, os.O_RDONLY)
    try:
        fcntl.flock(wfd, fcntl.LOCK_EX)
        if verify(entry, digest) is None:  # another process wrote it meanwhile
            return "cache entry, verified"
        again = os.path.lexists(entry)
        aside = f".{digest}-bad-{os.getpid()}-{time.monotonic_ns()}"
        if again:  # set aside (prune deletes it later), never used again
            os.rename(entry, root / aside)
        record = root / f"{digest}.json"
        if os.path.lexists(record):  # a damaged record (whatever it is: a link, a FIFO) is set aside too
            os.rename(record, root / f"{aside}.json")
            problem = f"{problem}; its record set aside as {root / f'{aside}.json'}"
            again = True
        _extract_into(path, root, entry, digest)
        prune(root)
    finally:
        os.close(wfd)
    return f"extracted again into the cache: {problem}" if again else "extracted into the cache"


def _extract_private(path) -> str:
    tmp = tempfile.mkdtemp(prefix="adcosim-fmu-")
    try:
        with zipfile.ZipFile(path) as z:
            _extract_archive(z, tmp, path)
    except BaseException:
        _remove_tree(tmp)
        raise
    return tmp


def _extract_into(path, root: Path, entry: Path, digest: str) -> None:
    """Unzip into a hidden folder beside ``entry``, compile, record, rename into place."""
    tmp = tempfile.mkdtemp(prefix=f".{entry.name}-", dir=root)
    try:
        with zipfile.ZipFile(path) as z:
            _extract_archive(z, tmp, path)
        # compiled once here, even under PYTHONDONTWRITEBYTECODE: imports then read the .pyc
        compileall.compile_dir(os.path.join(tmp, "resources"), quiet=2, workers=1)
        contents = _hash_tree(tmp)
        for folder, _, files in os.walk(tmp):  # read-only, whatever the umask: no later write
            for name in files:
                os.chmod(os.path.join(folder, name), 0o444)
            os.chmod(folder, 0o555)
        os.rename(tmp, entry)
        _write_manifest(root, digest, contents, _signatures(entry, contents))
    except BaseException:
        _remove_tree(tmp)
        raise


def verify(entry, digest: str) -> str | None:
    """Why the cache entry ``entry`` of the FMU of SHA-256 ``digest`` may not be used, or None.

    The cheap check (one ``lstat`` per recorded path) first; where an identity differs, the
    files are hashed and compared with the recorded digests.
    """
    entry = Path(entry)
    if not os.path.lexists(entry):
        return "no entry"
    manifest_path = entry.parent / f"{digest}.json"
    try:
        with os.fdopen(open_file(manifest_path), "rb") as stream:  # never a link, never blocked
            manifest = json.loads(stream.read(1 << 22))
        contents, signatures = manifest["files"], manifest["signatures"]
        if manifest.get("format") != _MANIFEST_FORMAT or manifest.get("fmu_sha256") != digest:
            return "its record is of another format or FMU"
    except (OSError, ValueError, KeyError, TypeError) as exc:  # UnsafeFileError: a link or FIFO as the record
        return "no complete record of its files" + (f" ({exc.problem.split(':')[0]})" if hasattr(exc, "problem")
                                                      else "")
    try:
        distrust = _distrust(os.stat(manifest_path), f"the record {manifest_path}")
        if distrust:
            return distrust
        if isinstance(signatures, dict) and _unchanged(entry, signatures):
            return None
        current = _signatures(entry, contents)
        actual = _hash_tree(entry)
    except (OSError, ValueError) as exc:
        return f"incomplete or unsafe: {exc}"
    if actual != contents:
        changed = sorted(set(actual) ^ set(contents) | {k for k in actual if contents.get(k) != actual[k]})
        return f"its files differ from those extracted ({', '.join(changed[:3])})"
    try:  # same content, new identities (a copied or restored cache): re-recorded
        _write_manifest(entry.parent, digest, contents, current)
    except OSError:
        pass
    return None


def _signatures(entry: Path, contents: dict) -> dict:
    """Per recorded path (the files, and every folder holding one): ``[mode, owner, inode,
    size, mtime, ctime]``, after checking it is a regular file or folder owned by you and
    writable by no one else.

    Raises
    ------
    OSError
        A path is missing.
    ValueError
        A path is a link or another kind of file, or is not to be trusted.
    """
    folders = {"."}
    for name in contents:
        parent = os.path.dirname(name)
        while parent and parent not in folders:
            folders.add(parent)
            parent = os.path.dirname(parent)
    out = {}
    for name, kind in [(f, stat.S_ISDIR) for f in sorted(folders)] + [(f, stat.S_ISREG) for f in contents]:
        st = os.lstat(entry / name)
        if not kind(st.st_mode):
            raise ValueError(f"{name} is not a regular {'folder' if kind is stat.S_ISDIR else 'file'}")
        distrust = _distrust(st, name)
        if distrust:
            raise ValueError(distrust)
        out[name] = _identity(st)
    return out


def _identity(st: os.stat_result) -> list:
    return [st.st_mode, st.st_uid, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]


def _unchanged(entry: Path, signatures: dict) -> bool:
    """Every recorded path has its recorded identity (the check at every use: one ``lstat``
    each; mode and owner were checked when they were recorded)."""
    base = f"{entry}{os.sep}"
    lstat = os.lstat
    try:
        for name, recorded in signatures.items():
            st = lstat(base + name)
            if [st.st_mode, st.st_uid, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns] != recorded:
                return False
    except OSError:
        return False
    return True


def _hash_tree(top) -> dict[str, str]:
    """Relative path -> SHA-256 of every file below ``top``; links and other kinds refused."""
    out = {}
    for folder, dirs, files in os.walk(top):
        for name in dirs + files:
            full = os.path.join(folder, name)
            st = os.lstat(full)
            if not (stat.S_ISDIR(st.st_mode) or stat.S_ISREG(st.st_mode)):
                raise ValueError(f"{os.path.relpath(full, top)} is not a regular file")
        for name in files:
            full = os.path.join(folder, name)
            with open(full, "rb") as stream:
                out[os.path.relpath(full, top).replace(os.sep, "/")] = hashlib.file_digest(stream, "sha256").hexdigest()
    return out


def _write_manifest(root: Path, digest: str, contents: dict, signatures: dict) -> None:
    target = atomic_write_text(root / f"{digest}.json", json.dumps(
        {"format": _MANIFEST_FORMAT, "fmu_sha256": digest, "files": contents, "signatures": signatures}))
    os.chmod(target, 0o644)  # whatever the umask: writable by you only


def _remove_tree(path) -> None:
    """Delete a folder whose sub-folders may be read-only (an entry)."""
    for folder, _, _ in os.walk(path):
        try:
            os.chmod(folder, 0o700)
        except OSError:
            pass
    shutil.rmtree(path, ignore_errors=True)


def prune(root: Path | None = None, keep: int = KEEP) -> list[str]:
    """Delete the cache entries beyond the ``keep`` most recently used that no process uses.

    Returns
    -------
    list of str
        The digests deleted.
    """
    root = cache_dir() if root is None else Path(root)
    if fcntl is None:
        return []
    try:
        locks = sorted(root.glob("*.lock"), key=lambda p: p.lstat().st_mtime, reverse=True)
    except OSError:
        return []
    deleted = []
    for lock in locks[keep:]:
        try:
            fd = _lock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except (OSError, UnsafeFileError):  # not a regular file (a link, a FIFO): not adcosim's to delete
            continue
        if fd is None:  # in use
            continue
        try:
            if (root / lock.stem).is_dir():
                _remove_tree(root / lock.stem)
            (root / f"{lock.stem}.json").unlink(missing_ok=True)
            lock.unlink()
            deleted.append(lock.stem)
        finally:
            os.close(fd)
    now = time.time()
    for partial in root.glob(".*-*"):
        try:
            st = partial.lstat()
            if now - st.st_mtime <= _STALE_PARTIAL_S:
                continue
            if stat.S_ISDIR(st.st_mode):
                _remove_tree(partial)
            elif "-bad-" in partial.name:  # a record set aside (a file, a link, a FIFO)
                partial.unlink()
        except OSError:
            pass
    return deleted
