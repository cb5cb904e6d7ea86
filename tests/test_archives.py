"""Archive bombs: every member and the total extracted are bounded, checked before anything is
read (declared sizes) and while extracting, in bounded memory; refused with one line, exit 2."""

import os
import struct
import subprocess
import sys
import zipfile

import pytest

from orchestration.cosim import archives, extraction
from orchestration.errors import ScenarioError


def _declare(path, member: str, size: int) -> None:
    """Rewrite the uncompressed size ``member`` declares (local and central headers): a bomb's
    header without a bomb's bytes."""
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    struct.pack_into("<I", data, info.header_offset + 22, size)
    central = data.find(b"PK\x01\x02")
    while central >= 0:
        name_len = struct.unpack_from("<H", data, central + 28)[0]
        if bytes(data[central + 46:central + 46 + name_len]).decode() == member:
            struct.pack_into("<I", data, central + 24, size)
        central = data.find(b"PK\x01\x02", central + 4)
    path.write_bytes(bytes(data))


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "orchestration", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=300)


def _one_line(done, code=2):
    assert done.returncode == code, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    return done.stderr


def test_declared_sizes_are_checked_before_anything_is_read(tmp_path):
    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(bomb, "w") as z:
        z.writestr("SystemStructure.ssd", "<x/>")
        z.writestr("resources/a.fmu", b"tiny")
    _declare(bomb, "SystemStructure.ssd", 2**31 - 1)  # 2 GiB of XML, as declared
    line = _one_line(_cli("run", bomb, "--out", tmp_path / "out"))
    assert "SystemStructure.ssd" in line and "ADCOSIM_MAX_MEMBER_MB" in line and "archive bomb" in line
    assert not (tmp_path / "out").exists()


def test_members_and_total_past_the_configured_limits_are_refused(tmp_path):
    limits = archives.ArchiveLimits(member=1000, total=1500, xml=100, members=3)
    path = tmp_path / "a.zip"
    for members, field in [({"a": 1001}, "ADCOSIM_MAX_MEMBER_MB"), ({"a": 800, "b": 800}, "ADCOSIM_MAX_EXTRACTED_MB"),
                           ({"a": 1, "b": 1, "c": 1, "d": 1}, "ADCOSIM_MAX_MEMBERS")]:
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            for name, size in members.items():
                z.writestr(name, bytes(size))
        with zipfile.ZipFile(path) as z, pytest.raises(ScenarioError, match=field):
            archives.extract(z, tmp_path, path, limits)
        with zipfile.ZipFile(path) as z, pytest.raises(ScenarioError, match=field):
            archives.check_archive(z, path, limits)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("big.xml", bytes(101))
    with zipfile.ZipFile(path) as z, pytest.raises(ScenarioError, match="ADCOSIM_MAX_XML_MB"):
        archives.read_member(z, "big.xml", path, limits)


def test_a_member_named_outside_the_archive_is_refused(tmp_path):
    path = tmp_path / "evil.zip"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("../../escaped.txt", "x")
    with zipfile.ZipFile(path) as z, pytest.raises(ScenarioError, match="outside the archive"):
        archives.extract(z, tmp_path / "in", path)
    assert not (tmp_path.parent / "escaped.txt").exists()


@pytest.mark.fmu
def test_an_fmu_bomb_fills_no_cache_and_a_bad_limit_is_one_line(tmp_path, built_fmus, monkeypatch):
    """A real FMU with 3 MiB of zeros added, the member limit at 2 MiB: refused at load (exit 2,
    one line), nothing written to the cache; extracting it anyway leaves no partial folder."""
    bomb = tmp_path / "Reference.fmu"
    with zipfile.ZipFile(built_fmus["Reference"]) as src, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info))
        dst.writestr("resources/zeros.bin", bytes(3 << 20))
    cache = tmp_path / "cache"
    env = {"ADCOSIM_CACHE": str(cache), "ADCOSIM_MAX_MEMBER_MB": "2"}
    line = _one_line(_cli("info", bomb, env=env))
    assert "resources/zeros.bin" in line and "2 MiB (ADCOSIM_MAX_MEMBER_MB)" in line
    assert not cache.exists()
    monkeypatch.setenv("ADCOSIM_CACHE", str(cache))
    monkeypatch.setenv("ADCOSIM_MAX_MEMBER_MB", "2")
    with pytest.raises(ScenarioError, match="archive bomb"):
        extraction.acquire(bomb)
    assert [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] == []
    line = _one_line(_cli("info", bomb, env={"ADCOSIM_MAX_MEMBER_MB": "lots"}))
    assert "ADCOSIM_MAX_MEMBER_MB" in line and "'lots'" in line
