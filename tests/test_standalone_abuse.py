"""The standalone FMU never harms its host (issue 22): a sanitizer build of every model driven
through legal and illegal calls and a deterministic fuzz of its state path, its sources strict
C99 for gcc and clang, user text escaped for every C standard, and a plain fmpy process that
valgrind finds clean.

``tests/fmu_abuse.c`` is compiled together with each FMU's own ``sources/*.c`` (FMI 2.0 and
FMI 3.0), with AddressSanitizer and UndefinedBehaviorSanitizer and no recovery: a memory error
or undefined behaviour anywhere in the FMU ends the run with an error.
"""

import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest
from fmpy import read_model_description

from orchestration.standalone.build import STANDALONE_MODELS
from orchestration.standalone.emit import c_string
from tests.test_fmus import Loaded

pytestmark = pytest.mark.fmu

HOST = Path(__file__).resolve().parent / "fmu_abuse.c"
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer")
STRICT = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-trigraphs", "-Werror")
RANDOM_BLOBS = 10000


def _compilers():
    return [cc for cc in ("gcc", "clang") if shutil.which(cc)]


@pytest.fixture(scope="session")
def sanitizer_cc(tmp_path_factory):
    """A C compiler whose AddressSanitizer and UndefinedBehaviorSanitizer link (clang first)."""
    probe = tmp_path_factory.mktemp("asan") / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    for cc in reversed(_compilers()):
        proc = subprocess.run([cc, *SANITIZE, "-o", str(probe.with_suffix("")), str(probe)], capture_output=True)
        if proc.returncode == 0:
            return cc
    pytest.skip("no C compiler with AddressSanitizer and UndefinedBehaviorSanitizer")


def _extract(fmu, folder):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder / "sources"


def _vrs(fmu, causality):
    """FMI 2.0 value references of the Real inputs/outputs (the FMI 3.0 ones, less 1)."""
    md = read_model_description(str(fmu))
    shift = 1 if md.fmiVersion.startswith("3") else 0
    return ",".join(str(v.valueReference - shift) for v in md.modelVariables
                    if v.causality == causality and v.type in ("Real", "Float64"))


def _fmus(request, version):
    return request.getfixturevalue("standalone_fmus" if version == "2" else "fmi3_fmus")


@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("name", STANDALONE_MODELS)
def test_a_sanitizer_build_survives_illegal_calls_and_a_fuzzed_state_path(request, sanitizer_cc, name, version,
                                                                         tmp_path):
    """Legal and illegal call sequences, every truncation and single-byte damage of a real state,
    damages with a repaired checksum and 10 000 random blobs: each refused with one log line or
    stepped without harm, and the real state then continues bit for bit (tests/fmu_abuse.c)."""
    fmu = _fmus(request, version)[name]
    src = _extract(fmu, tmp_path)
    exe = tmp_path / "abuse"
    compiled = subprocess.run([sanitizer_cc, "-std=c99", "-g", "-O0", *SANITIZE, f"-DABUSE_FMI3={int(version == '3')}",
                               f"-I{src}", "-o", str(exe), str(HOST), *map(str, sorted(src.glob("*.c"))), "-lm"],
                              capture_output=True, text=True, timeout=300)
    assert compiled.returncode == 0, compiled.stderr[-3000:]
    md = read_model_description(str(fmu))
    proc = subprocess.run([str(exe), md.guid, _vrs(fmu, "input"), _vrs(fmu, "output"), str(RANDOM_BLOBS), "22"],
                          capture_output=True, text=True, timeout=600,
                          env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0 and proc.stdout.startswith("ok "), (proc.stdout + proc.stderr)[-4000:]
    accepted = int(proc.stdout.split(" accepted")[0].split()[-1])
    assert accepted > 0, proc.stdout  # the checksum-repaired blobs reached the field checks


@pytest.mark.parametrize("version", ["2", "3"])
def test_sources_compile_warning_free_as_strict_c99_with_gcc_and_clang(request, version, tmp_path):
    """``cc -std=c99 -pedantic -Wall -Wextra -trigraphs -Werror sources/*.c``: every model's
    sources/ are exactly its translation units, and no compiler finds anything to say."""
    compilers = _compilers()
    if not compilers:
        pytest.skip("no gcc or clang")
    for name, fmu in _fmus(request, version).items():
        src = _extract(fmu, tmp_path / name)
        units = sorted(src.glob("*.c"))
        if version == "3":
            listed = sorted(e.get("name") for e in ElementTree.parse(src / "buildDescription.xml").iter("SourceFile"))
            assert listed == [u.name for u in units], name
        for cc in compilers:
            proc = subprocess.run([cc, *STRICT, "-fsyntax-only", f"-I{src}", *map(str, units)],
                                  capture_output=True, text=True, timeout=120)
            assert proc.returncode == 0 and not proc.stderr, f"{cc} {name}: {proc.stderr[-2000:]}"
        with zipfile.ZipFile(fmu) as z:
            assert not [n for n in z.namelist() if ".adcosim" in n], name  # no bookkeeping of adcosim's


def test_user_text_reads_back_as_itself_under_every_c_standard(tmp_path):
    """Every byte value and the sequences that end a literal early in an ISO mode (a trigraph
    ``??/``, backslash-newline, a quote) come back byte for byte from ``c_string``."""
    compilers = _compilers()
    if not compilers:
        pytest.skip("no gcc or clang")
    texts = ["??/", "a??/\nb", "\\\n", '"; int evil; "', "??=??(??)??'??<??!??>??-", "*/ /*", "%s%n",
             "".join(chr(i) for i in range(1, 128)), "é ü 漢字 \u2028"]
    source = tmp_path / "t.c"
    source.write_text("#include <stdio.h>\nstatic const char *const T[] = {"
                      + ", ".join(c_string(t) for t in texts)
                      + "};\nint main(void) { unsigned i; for (i = 0; i < sizeof T / sizeof T[0]; i++) "
                        "printf(\"%s%c\", T[i], 0); return 0; }\n")
    expected = b"".join(t.encode("utf-8") + b"\0" for t in texts)
    for cc in compilers:
        for std in ("-std=c89", "-std=c99", "-std=c11"):
            exe = tmp_path / f"t-{cc}{std}"
            proc = subprocess.run([cc, std, "-pedantic", "-trigraphs", "-Wall", "-Werror", "-o", str(exe),
                                   str(source)], capture_output=True, text=True)
            assert proc.returncode == 0, proc.stderr
            assert subprocess.run([str(exe)], capture_output=True).stdout == expected, (cc, std)


def test_a_plain_fmpy_process_with_standalone_fmus_is_valgrind_clean(standalone_fmus, tmp_path):
    """fmpy runs the Manipulator and the TransportDelay, saves, serializes, restores a state and
    is given truncated and damaged ones: valgrind reports no error inside the FMUs' libraries."""
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed")
    script = textwrap.dedent(f"""
        from fmpy import simulate_fmu, read_model_description, extract
        from fmpy.fmi2 import FMU2Slave
        for name in ("Manipulator", "TransportDelay"):
            path = {str(standalone_fmus["Manipulator"].parent)!r} + "/" + name + ".fmu"
            simulate_fmu(path, stop_time=0.01, step_size=1e-3)
            md = read_model_description(path)
            s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=name, instanceName="v")
            s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
            for k in range(20):
                s.doStep(k * 1e-3, 1e-3)
            blob = s.serializeFMUstate(s.getFMUstate())
            s.setFMUstate(s.deSerializeFMUstate(blob))
            cuts = [blob[:i] for i in range(0, min(len(blob), 2048), 8)] + [blob[:-9], blob[:len(blob) // 2]]
            for bad in cuts + [blob[:i] + bytes([blob[i] ^ 0x5A]) + blob[i + 1:]
                                                            for i in range(0, len(blob), max(1, len(blob) // 16))]:
                try:
                    s.setFMUstate(s.deSerializeFMUstate(bad))  # crashed the host before: a double free
                except Exception:
                    pass
            s.terminate(); s.freeInstance()
        print("done")
    """)
    proc = subprocess.run(["valgrind", "--error-exitcode=99", "--errors-for-leak-kinds=none", "-q",
                           sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert proc.stdout.strip().endswith("done"), proc.stderr[-3000:]
    ours = [line for line in proc.stderr.splitlines() if "Manipulator.so" in line or "TransportDelay.so" in line]
    assert not ours, proc.stderr[-4000:]  # a frame of an FMU's library in any valgrind report


def test_a_state_the_fmu_refuses_is_a_damaged_checkpoint_for_resume():
    """``adcosim resume`` with a checkpoint whose FMU state the FMU refuses: the user's input
    (exit 2, one line naming the slave), not a failed run."""
    import base64
    from types import SimpleNamespace

    from orchestration.errors import ScenarioError, SimulationError
    from orchestration.studies.runner import _restore

    def refuse(data):
        raise SimulationError("plant", "fmi2DeSerializeFMUstate", None, "FMU log: not an FMU state of Manipulator")

    slave = SimpleNamespace(name="plant", deserialize_state=refuse)
    cosim = SimpleNamespace(slaves=[slave], _elements=[])
    with pytest.raises(ScenarioError, match="not an FMU state.*damaged checkpoint") as refused:
        _restore(cosim, None, {"slaves": {"plant": base64.b64encode(b"x").decode()}}, Path("checkpoint.json"))
    assert refused.value.key == "slaves.plant" and refused.value.source == "checkpoint.json"


@pytest.mark.parametrize("name", ["Manipulator", "TransportDelay"])
def test_libfuzzer_finds_nothing_in_the_state_path(standalone_fmus, name, tmp_path):
    """Coverage-guided: libFuzzer mutates a real serialized state (``tests/fmu_fuzz.c``; its
    header repaired too, so mutations reach the field checks), 20 000 runs, sanitizers on."""
    if shutil.which("clang") is None:
        pytest.skip("no clang (libFuzzer)")
    fmu = standalone_fmus[name]
    src = _extract(fmu, tmp_path)
    md = read_model_description(str(fmu))
    exe = tmp_path / "fuzz"
    compiled = subprocess.run(["clang", "-g", "-O1", "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all",
                               f'-DFMU_GUID="{md.guid}"', f"-I{src}", f"-I{HOST.parent}", "-o", str(exe),
                               str(HOST.parent / "fmu_fuzz.c"), *map(str, sorted(src.glob("*.c"))), "-lm"],
                              capture_output=True, text=True, timeout=300)
    if compiled.returncode != 0 and "fuzzer" in compiled.stderr:
        pytest.skip(f"clang has no libFuzzer: {compiled.stderr.strip().splitlines()[-1]}")
    assert compiled.returncode == 0, compiled.stderr[-3000:]
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    slave = Loaded(fmu, "seed").initialize()
    for k in range(60):
        slave.fmu.doStep(k * 1e-3, 1e-3)
    state = slave.fmu.getFMUstate()
    (corpus / "real").write_bytes(slave.fmu.serializeFMUstate(state))
    slave.fmu.freeFMUstate(state)
    slave.free()
    proc = subprocess.run([str(exe), "-runs=20000", "-seed=22", f"-max_len={2 * (corpus / 'real').stat().st_size}",
                           str(corpus)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-4000:]


def test_the_memo_key_is_the_same_double_bit_for_bit(standalone_fmus, sanitizer_cc, tmp_path):
    """``adc_same`` (the key of a libm result the step takes from the outputs) compares the bits
    as one integer: 0.0 is not -0.0, a NaN is never the same (not even itself), every other
    double only itself; checked on the header of a built FMU, with the sanitizers."""
    src = _extract(standalone_fmus["AdaptiveController"], tmp_path)
    test = tmp_path / "same.c"
    test.write_text(textwrap.dedent("""\
        #include <stdio.h>
        #include "adcosim_model.h"
        int main(void) {
            const double v[] = {0.0, -0.0, 1.5, -1.5, 5e-324, -5e-324, HUGE_VAL, -HUGE_VAL, NAN, -NAN};
            int i, j, bad = 0;
            for (i = 0; i < 10; i++)
                for (j = 0; j < 10; j++)
                    if (adc_same(v[i], v[j]) != (i == j && i < 8)) { printf("%d %d\\n", i, j); bad = 1; }
            return bad;
        }
        """))
    exe = tmp_path / "same"
    compiled = subprocess.run([sanitizer_cc, *STRICT, *SANITIZE, f"-I{src}", "-o", str(exe), str(test), "-lm"],
                              capture_output=True, text=True)
    assert compiled.returncode == 0, compiled.stderr[-3000:]
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
