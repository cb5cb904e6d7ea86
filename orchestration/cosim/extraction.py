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
"""

from __future__ import annotations

import compileall
import hashlib
import os
import shutil
import tempfile
import time
import zipfile
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX (Windows): no shared cache, private extractions as before
    fcntl = None

__all__ = ["Extraction", "acquire", "cache_dir", "fmu_digest", "prune", "KEEP"]

KEEP = 32
"""Entries kept by :func:`prune` (the most recently used); an entry in use is never deleted."""

_STALE_PARTIAL_S = 3600.0
"""Hidden partial extractions older than this (a process killed while unzipping) are removed."""

_digests: dict[tuple, str] = {}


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
    """

    def __init__(self, directory: str, lock_fd: int | None):
        self.directory = directory
        self.cached = lock_fd is not None
        self._fd = lock_fd

    def release(self) -> None:
        """End this use: unlock the cache entry, or delete the private extraction."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # drops the shared lock
        elif self.directory and not self.cached:
            shutil.rmtree(self.directory, ignore_errors=True)
            self.directory = ""


def _lock(path: Path, mode: int) -> int | None:
    """Open and lock ``path``; None when non-blocking and busy. Retries until the locked file
    is the one at ``path`` (a pruner may have unlinked it meanwhile)."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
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
    """The extraction of the FMU at ``path``, from the cache (extracted there on first use).

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.fmu`` file.

    Returns
    -------
    Extraction
        Call :meth:`Extraction.release` when the instance using it is freed.
    """
    root = cache_dir()
    if fcntl is None:
        return Extraction(_extract_private(path), None)
    try:
        root.mkdir(parents=True, exist_ok=True)
        digest = fmu_digest(path)
        fd = _lock(root / f"{digest}.lock", fcntl.LOCK_SH)
    except OSError:  # no writable cache: a private extraction, as before the cache
        return Extraction(_extract_private(path), None)
    entry = root / digest
    try:
        if not entry.is_dir():
            _extract_into(path, root, entry)
            prune(root)
        os.utime(root / f"{digest}.lock")  # last use, for prune's order
    except BaseException:
        os.close(fd)
        raise
    return Extraction(str(entry), fd)


def _extract_private(path) -> str:
    tmp = tempfile.mkdtemp(prefix="adcosim-fmu-")
    try:
        with zipfile.ZipFile(path) as z:
            z.extractall(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return tmp


def _extract_into(path, root: Path, entry: Path) -> None:
    """Unzip into a hidden folder beside ``entry`` and rename it into place (atomic)."""
    tmp = tempfile.mkdtemp(prefix=f".{entry.name}-", dir=root)
    try:
        with zipfile.ZipFile(path) as z:
            z.extractall(tmp)
        # compiled once here, even under PYTHONDONTWRITEBYTECODE: imports then read the .pyc
        compileall.compile_dir(os.path.join(tmp, "resources"), quiet=2, workers=1)
        os.rename(tmp, entry)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not entry.is_dir():  # another process did not win the race: a real error
            raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
        locks = sorted(root.glob("*.lock"), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return []
    deleted = []
    for lock in locks[keep:]:
        fd = _lock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if fd is None:  # in use
            continue
        try:
            shutil.rmtree(root / lock.stem, ignore_errors=True)
            lock.unlink()
            deleted.append(lock.stem)
        finally:
            os.close(fd)
    now = time.time()
    for partial in root.glob(".*-*"):
        try:
            if partial.is_dir() and now - partial.stat().st_mtime > _STALE_PARTIAL_S:
                shutil.rmtree(partial, ignore_errors=True)
        except OSError:
            pass
    return deleted
