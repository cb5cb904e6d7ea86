"""Run a command on this machine as if no Python were installed: the no-Python harness.

:func:`run_without_python` runs a command under ``env -i`` inside a private mount namespace
(``unshare -m``) in which every Python installation is hidden: an empty tmpfs over each
installation prefix (pyenv, virtual environments, ``sys.prefix``/``sys.base_prefix``, bundled
interpreters under ``/opt`` or ``/usr/lib/...``, the standard-library folders
``/usr/lib/python3*``) and an empty file bound over each ``python*`` executable and
``libpython*`` library that sits in a shared system folder (``/usr/bin``,
``/usr/lib/x86_64-linux-gnu``...). Inside, no ``python`` runs and no libpython loads: what
works there works on a machine without Python. (A pythonfmu FMU fails there, which
``tests/test_standalone_hosts.py`` checks as the harness's positive control.)

The installations are found by :func:`python_installations` (a bounded walk of the usual
roots). Where ``unshare -m`` or ``mount`` is not permitted (no ``CAP_SYS_ADMIN``: most
containers not run as root), :func:`unavailable` says why and the tests skip.
"""

from __future__ import annotations

import functools
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["python_installations", "is_hidden", "unavailable", "run_without_python", "BARE_PATH"]

BARE_PATH = "/usr/bin:/bin"
"""``PATH`` inside the harness (``env -i``: nothing else is set unless given)."""

ROOTS = ("/usr/lib", "/usr/local", "/opt", "/root", "/home", "/srv", "/work", "/snap")
"""Where installations are looked for (besides the running Python's own prefixes)."""

MAX_DEPTH = 6
"""Folders below a root that are walked (deep enough for ``/opt/x/platform/bundled/bin``)."""

SYSTEM_DIRS = {"/usr/bin", "/bin", "/usr/local/bin", "/usr/sbin", "/sbin", "/usr/lib", "/lib", "/usr/lib64",
               "/lib64", "/usr/local/lib", "/usr/lib/x86_64-linux-gnu", "/lib/x86_64-linux-gnu",
               "/usr/lib/aarch64-linux-gnu", "/usr/lib/i386-linux-gnu"}
"""Shared folders: a Python file there is covered by itself, never the folder."""

_EXECUTABLE = re.compile(r"^python(3(\.\d+)?)?([dmu]+)?(-config)?$")
_LIBRARY = re.compile(r"^libpython\d")
_STDLIB = re.compile(r"^python\d(\.\d+)?$")
_PRUNE = {"site-packages", "dist-packages", "node_modules", ".git", "__pycache__", "proc", "sys"}


@functools.lru_cache(maxsize=1)
def python_installations() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(folders, files)`` to hide: installation prefixes and standard-library folders (each
    covered by a tmpfs), and Python executables/libraries in shared system folders (each
    covered by an empty file). Nested entries are dropped; this worktree is never hidden."""
    folders, files = set(), set()
    for prefix in {sys.prefix, sys.base_prefix, sys.exec_prefix, os.environ.get("VIRTUAL_ENV", ""),
                   os.environ.get("PYENV_ROOT", ""), os.path.expanduser("~/.pyenv"), os.environ.get("CONDA_PREFIX", "")}:
        if prefix and os.path.isdir(prefix) and os.path.realpath(prefix) not in ("/usr", "/usr/local", "/"):
            folders.add(os.path.realpath(prefix))
    for name in sorted(SYSTEM_DIRS):
        _scan_folder(os.path.realpath(name), folders, files)
    for root in ROOTS:
        _walk(root, folders, files)
    keep = Path(__file__).resolve().parent.parent
    folders = {f for f in folders if not (keep == Path(f) or Path(f) in keep.parents)}
    ordered = sorted(folders, key=len)
    outer = []
    for folder in ordered:
        if not any(folder == o or folder.startswith(o.rstrip("/") + "/") for o in outer):
            outer.append(folder)
    covered = [f for f in sorted(files) if os.path.exists(f) and not any(f.startswith(o + "/") for o in outer)]
    return tuple(outer), tuple(covered)


def is_hidden(path) -> bool:
    """True if the harness covers ``path`` (a file or folder, symlinks resolved)."""
    real = os.path.realpath(path)
    folders, files = python_installations()
    return real in {os.path.realpath(f) for f in files} or any(
        real == os.path.realpath(f) or real.startswith(os.path.realpath(f).rstrip("/") + "/") for f in folders)


def _scan_folder(folder, folders, files):
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        if entry.is_dir():
            if _STDLIB.match(entry.name) and folder in SYSTEM_DIRS:
                folders.add(os.path.join(folder, entry.name))
        elif _EXECUTABLE.match(entry.name) or _LIBRARY.match(entry.name):
            _classify(os.path.join(folder, entry.name), folders, files)


def _classify(path, folders, files):
    folder = os.path.realpath(os.path.dirname(path))
    path = os.path.join(folder, os.path.basename(path))
    if folder in SYSTEM_DIRS:
        files.add(path)
    elif os.path.basename(folder) in ("bin", "lib", "lib64", "Scripts"):
        folders.add(os.path.dirname(folder))
    else:
        folders.add(folder)


def _walk(root, folders, files):
    base = root.rstrip("/").count("/")
    for folder, dirs, names in os.walk(root, followlinks=False):
        depth = folder.count("/") - base
        for name in names:
            if _EXECUTABLE.match(name) or _LIBRARY.match(name):
                _classify(os.path.join(folder, name), folders, files)
        kept = []
        for d in dirs:
            if d in _PRUNE:
                continue
            if _STDLIB.match(d):   # a standard library: its prefix is found from bin/ or lib/
                if folder in SYSTEM_DIRS:
                    folders.add(os.path.join(folder, d))
                continue
            kept.append(d)
        dirs[:] = kept if depth < MAX_DEPTH else []


@functools.lru_cache(maxsize=1)
def unavailable() -> str | None:
    """Why the harness cannot run here (None if it can)."""
    for tool in ("unshare", "mount", "env"):
        if shutil.which(tool) is None:
            return f"no {tool} on PATH (util-linux)"
    with tempfile.TemporaryDirectory(prefix="adcosim-nopy-") as tmp:
        probe = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                                f"mount -t tmpfs -o size=64k tmpfs {shlex.quote(tmp)}"],
                               capture_output=True, text=True)
    if probe.returncode != 0:
        return "unshare -m with a tmpfs mount is not permitted here: " + \
            ((probe.stderr.strip().splitlines() or ["no CAP_SYS_ADMIN"])[-1])
    return None


def harness_script(folders, files, empty: str) -> str:
    """The shell script run in the new mount namespace before ``exec env -i ...``."""
    lines = ["set -e"]  # files first: a symlink among them may point into a folder hidden next
    lines += [f"mount --bind {shlex.quote(empty)} {shlex.quote(f)}" for f in files]
    lines += [f"mount -t tmpfs -o size=64k,mode=0755 tmpfs {shlex.quote(f)}" for f in folders]
    return "\n".join(lines) + '\nexec env -i "$@"\n'


def run_without_python(command, env=None, cwd=None, timeout=300) -> subprocess.CompletedProcess:
    """Run ``command`` (a list) with every Python hidden, in a bare environment.

    Parameters
    ----------
    command : sequence of str
        The program and its arguments (absolute paths or found on :data:`BARE_PATH`).
    env : dict, optional
        Variables set inside, besides ``PATH`` (e.g. ``WINEPREFIX``).
    cwd, timeout
        As for :func:`subprocess.run`; the output is captured as text.

    Raises
    ------
    RuntimeError
        If the harness cannot run here (check :func:`unavailable` first).
    """
    reason = unavailable()
    if reason:
        raise RuntimeError(reason)
    folders, files = python_installations()
    variables = {"PATH": BARE_PATH, **(env or {})}
    with tempfile.NamedTemporaryFile(prefix="adcosim-nopy-empty-") as empty:
        os.chmod(empty.name, 0o444)
        script = harness_script(folders, files, empty.name)
        return subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script, "harness",
                               *(f"{k}={v}" for k, v in variables.items()), *map(str, command)],
                              capture_output=True, text=True, cwd=cwd, timeout=timeout)
