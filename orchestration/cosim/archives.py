"""Reading zip archives (FMUs, SSP files) within size limits: no archive bomb gets through.

A zip member declares its uncompressed size, and :mod:`zipfile` never returns more bytes than
declared (then the CRC check fails), so the declared sizes bound what a read or an extraction
can produce. :func:`check_archive` compares them with :class:`ArchiveLimits` before anything is
read; :func:`read_member` and :func:`extract` also count the bytes they really produce, in
chunks of :data:`CHUNK` bytes (bounded memory), and stop at the first one past a limit.

The limits (defaults fit real FMUs and SSP files, which hold at most a few hundred MB) are set by
environment variables, in MiB:

============================  =======  ===============================================
variable                      default  bounds
============================  =======  ===============================================
``ADCOSIM_MAX_MEMBER_MB``     512      one member (a binary, a bundled FMU)
``ADCOSIM_MAX_EXTRACTED_MB``  1024     the sum of the members of one archive
``ADCOSIM_MAX_XML_MB``        64       an XML member read into memory (model or system
                                       description, parameter set)
``ADCOSIM_MAX_MEMBERS``       100000   the number of members (a count, not MiB)
============================  =======  ===============================================

Every refusal is a :class:`orchestration.errors.ScenarioError` naming the archive, the member
and the limit (exit 2 on the command line).
"""

from __future__ import annotations

import contextlib
import os
import struct
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..errors import ScenarioError

__all__ = ["ArchiveLimits", "check_archive", "read_member", "extract", "extract_member", "CHUNK"]

CHUNK = 1 << 20
"""Bytes read at a time [B]."""

_MIB = 1 << 20
_VARIABLES = {  # field -> (environment variable, default, scale)
    "member": ("ADCOSIM_MAX_MEMBER_MB", 512, _MIB),
    "total": ("ADCOSIM_MAX_EXTRACTED_MB", 1024, _MIB),
    "xml": ("ADCOSIM_MAX_XML_MB", 64, _MIB),
    "members": ("ADCOSIM_MAX_MEMBERS", 100_000, 1),
}


@dataclass(frozen=True)
class ArchiveLimits:
    """Size limits of one archive.

    Attributes
    ----------
    member : int
        Largest uncompressed member [B].
    total : int
        Largest sum of the uncompressed members [B].
    xml : int
        Largest member read into memory [B].
    members : int
        Most members.
    """

    member: int
    total: int
    xml: int
    members: int

    @classmethod
    def from_environment(cls, environ=None) -> "ArchiveLimits":
        """The limits set by the environment (see the module docstring), else the defaults.

        Raises
        ------
        ScenarioError
            A variable that is not a number > 0.
        """
        environ = os.environ if environ is None else environ
        values = {}
        for field, (name, default, scale) in _VARIABLES.items():
            text = environ.get(name)
            if text is None or text == "":
                values[field] = default * scale
                continue
            try:
                number = float(text)
            except ValueError:
                number = float("nan")
            if not (0 < number < 1e12):
                raise ScenarioError(name, "", f"{text!r} is not a number > 0 (MiB; a count for ADCOSIM_MAX_MEMBERS)")
            values[field] = int(number * scale)
        return cls(**values)

    def describe(self, field: str) -> str:
        """``"512 MiB (ADCOSIM_MAX_MEMBER_MB)"``: a limit as a message names it."""
        name, _, scale = _VARIABLES[field]
        value = getattr(self, field)
        amount = f"{value / scale:g} MiB" if scale == _MIB else f"{value}"
        return f"{amount} ({name})"


def check_archive(archive: zipfile.ZipFile, source, limits: ArchiveLimits | None = None) -> int:
    """Refuse an archive whose declared sizes exceed the limits, before any member is read.

    Parameters
    ----------
    archive : zipfile.ZipFile
        The open archive.
    source : str or pathlib.Path
        The file named in a refusal.
    limits : ArchiveLimits, optional
        Default: :meth:`ArchiveLimits.from_environment`.

    Returns
    -------
    int
        The declared total of the uncompressed members [B].

    Raises
    ------
    ScenarioError
        Too many members, a member or the total too large, or a member named outside the
        archive (absolute, or with ``..``).
    """
    limits = limits or ArchiveLimits.from_environment()
    infos = archive.infolist()
    if len(infos) > limits.members:
        raise ScenarioError(str(source), "", f"holds {len(infos)} members, more than {limits.describe('members')}")
    _check_unique(infos, source)
    total = 0
    for info in infos:
        _check_name(info.filename, source)
        if info.file_size > limits.member:
            raise ScenarioError(str(source), info.filename, f"is {_size(info.file_size)} uncompressed, more than "
                                f"{limits.describe('member')}: refused as an archive bomb")
        total += info.file_size
    if total > limits.total:
        raise ScenarioError(str(source), "", f"holds {_size(total)} uncompressed, more than "
                            f"{limits.describe('total')}: refused as an archive bomb")
    return total


def read_member(archive: zipfile.ZipFile, name: str, source, limits: ArchiveLimits | None = None) -> bytes:
    """The content of one (XML) member, at most ``limits.xml`` bytes, read in chunks.

    Raises
    ------
    KeyError
        No such member (as :meth:`zipfile.ZipFile.read`).
    ScenarioError
        The member is larger than ``limits.xml`` (declared or read).
    """
    limits = limits or ArchiveLimits.from_environment()
    info = archive.getinfo(name)
    _check_unique(archive.infolist(), source)
    too_big = ScenarioError(str(source), name, f"is {_size(info.file_size)} uncompressed, more than "
                            f"{limits.describe('xml')} read into memory: refused")
    if info.file_size > limits.xml:
        raise too_big
    parts, size = [], 0
    with _damaged(source, info), archive.open(info) as stream:
        while chunk := stream.read(CHUNK):
            size += len(chunk)
            if size > limits.xml:
                raise too_big
            parts.append(chunk)
    return b"".join(parts)


@contextlib.contextmanager
def _damaged(source, info: zipfile.ZipInfo):
    """A member that cannot be read as declared (a bad CRC, sizes that disagree with the data, a
    cut or garbled stream, an unknown compression) is refused in one line naming it."""
    try:
        yield
    except (zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError, RuntimeError, ValueError,
            struct.error) as exc:
        if isinstance(exc, ScenarioError):
            raise
        text = " ".join(str(exc).split())[:120] or type(exc).__name__
        raise ScenarioError(str(source), info.filename, f"is damaged ({text}): refused") from None


def _check_unique(infos, source) -> None:
    """Refuse an archive holding two members of one name (which one is read is the reader's guess)."""
    seen = set()
    for info in infos:
        name = info.filename.replace("\\", "/")
        if name in seen:
            raise ScenarioError(str(source), info.filename, "is in the archive twice: refused (a member name "
                                "must be unique)")
        seen.add(name)


def extract(archive: zipfile.ZipFile, destination, source, limits: ArchiveLimits | None = None) -> int:
    """Extract every member into ``destination``, checked before and counted while writing.

    Parameters
    ----------
    archive : zipfile.ZipFile
    destination : str or pathlib.Path
        An existing folder.
    source : str or pathlib.Path
        The file named in a refusal.
    limits : ArchiveLimits, optional

    Returns
    -------
    int
        Bytes written.

    Raises
    ------
    ScenarioError
        As :func:`check_archive`, or when a member produces more than allowed while it is
        written (the files written so far stay: the caller removes its folder).
    """
    limits = limits or ArchiveLimits.from_environment()
    check_archive(archive, source, limits)
    root = Path(destination)
    written = 0
    for info in archive.infolist():
        target = root.joinpath(*PurePosixPath(info.filename).parts)
        if info.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        written += extract_member(archive, info, target, source, limits, limits.total - written)
    return written


def extract_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, target, source,
                   limits: ArchiveLimits | None = None, room: int | None = None) -> int:
    """Write one member to the file ``target`` in chunks, at most ``limits.member`` bytes (and
    at most ``room`` bytes, what is left of the total); the bytes written.

    Raises
    ------
    ScenarioError
        The member produces more than allowed (the partial file stays: the caller removes it).
    """
    limits = limits or ArchiveLimits.from_environment()
    if info.file_size > limits.member:
        raise ScenarioError(str(source), info.filename, f"is {_size(info.file_size)} uncompressed, more than "
                            f"{limits.describe('member')}: refused as an archive bomb")
    bound, field = (limits.member, "member") if room is None or room >= limits.member else (room, "total")
    size = 0
    with _damaged(source, info), archive.open(info) as stream, open(target, "wb") as out:
        while chunk := stream.read(CHUNK):
            size += len(chunk)
            if size > bound:
                raise ScenarioError(str(source), info.filename, f"extracts to more than {limits.describe(field)}: "
                                    "refused as an archive bomb")
            out.write(chunk)
    return size


def _check_name(name: str, source) -> None:
    path = PurePosixPath(name.replace("\\", "/"))
    if path.is_absolute() or ".." in path.parts or (path.parts and ":" in path.parts[0]):
        raise ScenarioError(str(source), name, "a member named outside the archive (absolute or with '..'): refused")


def _size(n: int) -> str:
    return f"{n / _MIB:.1f} MiB" if n >= _MIB else f"{n} B"
