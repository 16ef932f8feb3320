"""What the build changes in pythonfmu's FMUs (flexcosim.packaging.pythonfmu_patch), checked on the
built FMUs: the shipped binary is pythonfmu's with exactly the verified patches, which
disassemble as intended; failing calls return fmi2Error, never crash the host and leave the
instance usable; two builds of one FMU in one process each run their own code; sys.path is
clean after the instances are freed; instantiate/free cycles retain little memory.

Every host here is a separate Python process driving the FMUs through FMPy, so that a crash
shows as its exit status.
"""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
import sys
import textwrap
import zipfile
from importlib.metadata import distribution
from pathlib import Path

import pytest
from fmpy import read_model_description
from paths import HELPERS

from flexcosim.packaging.pythonfmu_patch import (
    INSTANCE_CHECKS,
    INSTANCE_CHECKS_AT,
    INSTANCE_DATA_AT,
    INSTANCE_MESSAGES,
    LINUX64_PATCHES,
    RESOURCES_CHECK,
    RESOURCES_CHECK_AT,
    WIN64_PATCHES,
    PatchError,
    elf_symbol_offset,
    instance_data,
    instance_tag,
    linux64_file_patches,
    patch_pythonfmu_binary,
    patch_pythonfmu_win64_binary,
    pe_rva_offset,
    rename_imports,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
TESTS = HELPERS
FMU_NAMES = ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator")


def fmu_path(built: Path, name: str) -> Path:
    return built / "fmus" / f"{name}.fmu"


def pythonfmu_binary(platform: str = "linux64") -> bytes:
    """A binary of the installed pythonfmu distribution (``import pythonfmu`` may find a copy
    an FMU loaded earlier in this process put on sys.path, which has no binaries)."""
    name = "libpythonfmu-export.so" if platform == "linux64" else "pythonfmu-export.dll"
    return Path(distribution("pythonfmu").locate_file(
        f"pythonfmu/resources/binaries/{platform}/{name}")).read_bytes()


def run_host(script: str, *args: str) -> subprocess.CompletedProcess:
    """Run ``script`` (tests/ importable) in a fresh Python process: a crash is its exit code."""
    prelude = f"import sys\nsys.path.insert(0, {str(TESTS)!r})\n"
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(script), *args],
                          capture_output=True, text=True, timeout=300, cwd=REPO_ROOT)


# -- the binary -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FMU_NAMES)
def test_shipped_binary_is_pythonfmus_with_the_patches_only(built: Path, name: str) -> None:
    with zipfile.ZipFile(fmu_path(built, name)) as archive:
        shipped = archive.read(f"binaries/linux64/{name}.so")
        names = archive.namelist()
    assert not [n for n in names if n.endswith("/builder.py")]
    assert [n for n in names if re.fullmatch(r"resources/pythonfmu_b[0-9a-f]{10}/fmi2slave\.py", n)]
    original = pythonfmu_binary()
    guid = read_model_description(str(fmu_path(built, name))).guid
    assert shipped == patch_pythonfmu_binary(original, name, guid)
    changed = {i for i, (a, b) in enumerate(zip(original, shipped, strict=True)) if a != b}
    patched = set()
    for patch in LINUX64_PATCHES:
        at = elf_symbol_offset(original, patch.symbol) + patch.offset
        assert original[at:at + len(patch.original)] == patch.original
        patched |= set(range(at, at + len(patch.replacement)))
    for file_patch in linux64_file_patches(name, guid):
        at = file_patch.offset
        assert original[at:at + len(file_patch.original)] == file_patch.original
        patched |= set(range(at, at + len(file_patch.replacement)))
    assert changed <= patched and len(changed) >= len(LINUX64_PATCHES)


def _disassemble(image_path: Path, symbol: bytes, start: int, length: int) -> str:
    offset = elf_symbol_offset(image_path.read_bytes(), symbol)  # == vaddr in .text here
    result = subprocess.run(["objdump", "-d", "--no-show-raw-insn", f"--start-address={offset + start}",
                             f"--stop-address={offset + start + length}", str(image_path)],
                            capture_output=True, text=True, check=True)
    return result.stdout


def test_patched_code_disassembles_as_intended(built: Path, tmp_path: Path) -> None:
    """objdump (binutils) reads the patched instructions independently of the patch table."""
    if shutil.which("objdump") is None or shutil.which("readelf") is None:
        pytest.skip("binutils (objdump, readelf) not installed")
    with zipfile.ZipFile(fmu_path(built, "FlexibleLinkPlant")) as archive:
        shipped = tmp_path / "shipped.so"
        shipped.write_bytes(archive.read("binaries/linux64/FlexibleLinkPlant.so"))
    finalize, handle, constructor = (LINUX64_PATCHES[0].symbol, LINUX64_PATCHES[1].symbol,
                                     LINUX64_PATCHES[3].symbol)
    lines = _disassemble(shipped, finalize, 0, 5).splitlines()
    assert "endbr64" in lines[-2] and lines[-1].split()[-1] == "ret"
    assert f"jmp    {elf_symbol_offset(shipped.read_bytes(), handle) + 0xea:x} <" \
        in _disassemble(shipped, handle, 0x9C, 2)
    throw_type = _disassemble(shipped, handle, 0x370, 7)
    assert "mov    0x10041(%rip),%rsi" in throw_type and "# 443d8" in throw_type
    relocations = subprocess.run(["readelf", "-rW", str(shipped)], capture_output=True, text=True,
                                 check=True).stdout
    assert any("R_X86_64_64" in line and "_ZTISt13runtime_error" in line
               for line in relocations.splitlines() if line.startswith("00000000000443d8 "))
    assert f"jmp    {elf_symbol_offset(shipped.read_bytes(), constructor) + 0x116b:x} <" \
        in _disassemble(shipped, constructor, 0x1153, 2)


def test_log_filter_disassembles_as_intended(built: Path, tmp_path: Path) -> None:
    """PyLogger::log calls the filter in finalizePythonInterpreter's dead code, which tests
    the last 8 bytes of the message ("wn error") before the logging flag and returns."""
    if shutil.which("objdump") is None:
        pytest.skip("binutils (objdump) not installed")
    with zipfile.ZipFile(fmu_path(built, "FlexibleLinkPlant")) as archive:
        shipped = tmp_path / "shipped.so"
        shipped.write_bytes(archive.read("binaries/linux64/FlexibleLinkPlant.so"))
    log = next(p.symbol for p in LINUX64_PATCHES if b"PyLogger" in p.symbol)
    filter_at = next(p for p in LINUX64_PATCHES if p.symbol == b"finalizePythonInterpreter"
                     and p.offset == 8)
    image = shipped.read_bytes()
    call = _disassemble(shipped, log, 0x27, 9)
    target = elf_symbol_offset(image, filter_at.symbol) + filter_at.offset
    assert f"call   {target:x} <" in call and "mov    %al,0x10(%rsp)" in call
    code = [line.split("\t")[-1] for line in _disassemble(
        shipped, filter_at.symbol, filter_at.offset, len(filter_at.replacement)).splitlines()
        if line.startswith("   ")]
    assert [c.split()[0] for c in code] == ["mov", "cmp", "jb", "mov", "mov", "movabs", "cmp",
                                             "je", "cmpb", "mov", "ret"], code
    assert "$0x726f727265206e77" in code[5] and code[8] == "cmpb   $0x0,0x8(%rdi)"


def test_resources_check_is_its_assembly_source_and_is_reached(built: Path, tmp_path: Path) -> None:
    """RESOURCES_CHECK is flexcosim/packaging/pythonfmu_resources_check.S assembled (when binutils'
    assembler is here), in the padding of the executable segment, which now covers it, and
    fmi2Instantiate jumps to it first."""
    for tool in ("as", "objcopy", "objdump", "readelf"):
        if shutil.which(tool) is None:
            pytest.skip(f"binutils ({tool}) not installed")
    source = REPO_ROOT / "orchestrator" / "flexcosim" / "packaging" / "pythonfmu_resources_check.S"
    subprocess.run(["as", "--64", str(source), "-o", str(tmp_path / "check.o")], check=True)
    subprocess.run(["objcopy", "-O", "binary", "-j", ".text", str(tmp_path / "check.o"),
                    str(tmp_path / "check.bin")], check=True)
    assembled = (tmp_path / "check.bin").read_bytes()
    jump = assembled.index(bytes.fromhex("e900000000"))
    assert assembled[:jump + 1] == RESOURCES_CHECK[:jump + 1]
    assert assembled[jump + 5:] == RESOURCES_CHECK[jump + 5:]
    with zipfile.ZipFile(fmu_path(built, "FlexibleLinkPlant")) as archive:
        shipped = tmp_path / "shipped.so"
        shipped.write_bytes(archive.read("binaries/linux64/FlexibleLinkPlant.so"))
    entry = _disassemble(shipped, b"fmi2Instantiate", 4, 6)
    assert f"jmp    {INSTANCE_CHECKS_AT:x}" in entry  # which calls the resources check
    image = shipped.read_bytes()
    (back,) = struct.unpack_from("<i", image, RESOURCES_CHECK_AT + jump + 1)
    assert image[RESOURCES_CHECK_AT:RESOURCES_CHECK_AT + len(RESOURCES_CHECK)] == RESOURCES_CHECK
    assert RESOURCES_CHECK_AT + jump + 5 + back == elf_symbol_offset(image, b"fmi2Instantiate") + 0xA
    segments = subprocess.run(["readelf", "-lW", str(shipped)], capture_output=True, text=True,
                              check=True).stdout
    code = next(line.split() for line in segments.splitlines() if "R E" in line)
    assert int(code[1], 16) + int(code[4], 16) >= RESOURCES_CHECK_AT + len(RESOURCES_CHECK)


def _assembled_instance_checks(tmp_path: Path) -> tuple[bytes, bytes, dict[str, int]]:
    """flexcosim/packaging/pythonfmu_instance_checks.S assembled and linked where the build puts it:
    its .text, its .rodata and its symbols' addresses."""
    source = REPO_ROOT / "orchestrator" / "flexcosim" / "packaging" / "pythonfmu_instance_checks.S"
    linked = tmp_path / "checks.elf"
    subprocess.run(["as", "--64", str(source), "-o", str(tmp_path / "checks.o")], check=True)
    subprocess.run(["ld", f"-Ttext={INSTANCE_CHECKS_AT:#x}",
                    f"--section-start=.rodata={INSTANCE_DATA_AT:#x}", "-e", "0", "-o", str(linked),
                    str(tmp_path / "checks.o")], check=True)
    parts = []
    for section in (".text", ".rodata"):
        subprocess.run(["objcopy", "-O", "binary", "-j", section, str(linked),
                        str(tmp_path / f"checks{section}")], check=True)
        parts.append((tmp_path / f"checks{section}").read_bytes())
    listing = subprocess.run(["nm", str(linked)], capture_output=True, text=True, check=True).stdout
    symbols = {fields[2]: int(fields[0], 16) for fields in map(str.split, listing.splitlines())}
    return parts[0], parts[1], symbols


def test_instance_checks_are_their_assembly_source_and_are_reached(built: Path,
                                                                   tmp_path: Path) -> None:
    """INSTANCE_CHECKS and INSTANCE_MESSAGES are flexcosim/packaging/pythonfmu_instance_checks.S as
    binutils assembles and links it at their addresses; the FMU's data (tag, GUID, model) sits
    where that code reads it; fmi2FreeInstance and handle_py_exception reach the code, the
    PyErr_Fetch it moved is gone, and both segments declare what was added to them."""
    for tool in ("as", "ld", "objcopy", "objdump", "readelf", "nm"):
        if shutil.which(tool) is None:
            pytest.skip(f"binutils ({tool}) not installed")
    text, rodata, symbols = _assembled_instance_checks(tmp_path)
    assert text == INSTANCE_CHECKS
    assert rodata[:len(INSTANCE_MESSAGES)] == INSTANCE_MESSAGES
    assert symbols["tag"] == INSTANCE_DATA_AT + len(INSTANCE_MESSAGES)
    assert symbols["guid"] == symbols["tag"] + 4 and symbols["model"] == symbols["guid"] + 64
    with zipfile.ZipFile(fmu_path(built, "NesoAtsmcController")) as archive:
        shipped = tmp_path / "shipped.so"
        shipped.write_bytes(archive.read("binaries/linux64/NesoAtsmcController.so"))
    image = shipped.read_bytes()
    guid = read_model_description(str(fmu_path(built, "NesoAtsmcController"))).guid
    data = instance_data("NesoAtsmcController", guid)
    assert image[INSTANCE_DATA_AT:INSTANCE_DATA_AT + len(data)] == data
    assert image[symbols["tag"]:symbols["tag"] + 4] == instance_tag(guid)
    assert image[symbols["guid"]:symbols["guid"] + 64].rstrip(b"\0") == guid.encode()
    assert image[symbols["model"]:symbols["model"] + 20] == b"NesoAtsmcController\0"
    assert f"jmp    {symbols['free_instance']:x}" in _disassemble(shipped, b"fmi2FreeInstance", 4, 5)
    handle = LINUX64_PATCHES[1].symbol
    assert f"call   {symbols['flush']:x}" in _disassemble(shipped, handle, 0x69, 5)
    assert "nopl" in _disassemble(shipped, handle, 0x101, 5)
    segments = subprocess.run(["readelf", "-lW", str(shipped)], capture_output=True, text=True,
                              check=True).stdout
    loads = [line.split() for line in segments.splitlines() if line.strip().startswith("LOAD")]
    code, read_only = loads[1], loads[2]
    assert code[-3:-1] == ["R", "E"] and read_only[-2] == "R"
    assert int(code[2], 16) + int(code[4], 16) == INSTANCE_CHECKS_AT + len(INSTANCE_CHECKS)
    assert int(read_only[2], 16) + int(read_only[4], 16) == INSTANCE_DATA_AT + len(data) <= 0x43000


def test_another_binary_is_refused() -> None:
    for platform, patch in (("linux64", lambda image: patch_pythonfmu_binary(image, "M", "g")),
                            ("win64", patch_pythonfmu_win64_binary)):
        image = bytearray(pythonfmu_binary(platform))
        image[-1] ^= 0xFF
        with pytest.raises(PatchError, match="SHA-256"):
            patch(bytes(image))


def test_a_guid_or_model_name_that_does_not_fit_is_refused() -> None:
    with pytest.raises(PatchError, match="at most 63 bytes"):
        instance_data("M", "g" * 64)
    with pytest.raises(PatchError, match="too long"):
        instance_data("M" * 2000, "g")


_IMAGE_BASE = 0x180000000  # of pythonfmu's DLL


def _pe_imports(image: bytes) -> dict[int, str]:
    """Virtual address of each import slot of a PE32+ image -> the imported name."""
    (header,) = struct.unpack_from("<I", image, 0x3C)
    (directory,) = struct.unpack_from("<I", image, header + 24 + 112 + 8)  # data directory 1
    slots, at = {}, pe_rva_offset(image, directory)
    while struct.unpack_from("<I", image, at + 16)[0]:
        names, _, _, _, first = struct.unpack_from("<IIIII", image, at)
        for i in range(10_000):
            (entry,) = struct.unpack_from("<Q", image, pe_rva_offset(image, names) + 8 * i)
            if not entry:
                break
            start = pe_rva_offset(image, entry & 0x7FFFFFFF) + 2
            slots[_IMAGE_BASE + first + 8 * i] = image[start:image.index(b"\0", start)].decode()
        at += 20
    return slots


def _pe_code(path: Path, start: int, stop: int) -> list[str]:
    """objdump's instructions (mnemonic and operands) at virtual addresses [start, stop)."""
    listing = subprocess.run(["objdump", "-d", "--no-show-raw-insn", f"--start-address={start}",
                              f"--stop-address={stop}", str(path)],
                             capture_output=True, text=True, check=True).stdout
    return [line.split("\t", 1)[1].strip() for line in listing.splitlines()
            if re.match(r"\s+[0-9a-f]+:\t", line)]


def _type_names(image: bytes, array_rva: int) -> list[str]:
    """The type names in an MSVC CatchableTypeArray (count, then RVAs of CatchableTypes)."""
    at = pe_rva_offset(image, array_rva)
    (count,) = struct.unpack_from("<I", image, at)
    names = []
    for i in range(count):
        (catchable,) = struct.unpack_from("<I", image, at + 4 + 4 * i)
        (descriptor,) = struct.unpack_from("<I", image, pe_rva_offset(image, catchable) + 4)
        start = pe_rva_offset(image, descriptor) + 16  # after the vftable and spare pointers
        names.append(image[start:image.index(b"\0", start)].decode())
    return names


def test_win64_patches_read_as_intended(built: Path, tmp_path: Path) -> None:
    """The DLL has no symbols and there is no Windows here: what each patched place is and
    does is read back with objdump (PE support of binutils) and from the image's own tables."""
    if shutil.which("objdump") is None:
        pytest.skip("binutils (objdump) not installed")
    original = pythonfmu_binary("win64")
    with zipfile.ZipFile(fmu_path(built, "FlexibleLinkPlant")) as archive:
        shipped = archive.read("binaries/win64/FlexibleLinkPlant.dll")
    assert shipped == patch_pythonfmu_win64_binary(original)
    changed = {i for i, (a, b) in enumerate(zip(original, shipped, strict=True)) if a != b}
    assert changed <= {i for p in WIN64_PATCHES
                       for i in range(pe_rva_offset(original, p.rva), pe_rva_offset(original, p.rva) + 16)}
    before, after = tmp_path / "original.dll", tmp_path / "shipped.dll"
    before.write_bytes(original)
    after.write_bytes(shipped)
    imports = _pe_imports(original)
    va = _IMAGE_BASE

    def called(instruction: str) -> str:
        return imports[int(instruction.rsplit("# ", 1)[1], 16)]

    # handle_py_exception: PyErr_Occurred, then the call patched, then the message
    code = _pe_code(before, va + 0x18506, va + 0x18560)
    assert called(code[0]) == "PyErr_Occurred" and code[-1].endswith("# 0x18001e9f8")
    message = pe_rva_offset(original, 0x1E9F8)
    assert original[message:message + 32] == b"Fatal py exception encountered: "
    assert _pe_code(before, va + 0x1852F, va + 0x18534) == ["call   0x180016a30"]
    assert _pe_code(after, va + 0x1852F, va + 0x18534) == ["call   0x180016ab0"]
    clean = _pe_code(before, va + 0x16A30, va + 0x16A8E)
    assert clean[3] == "call   0x180016ab0"  # cleanPyObject calls clearLogBuffer first
    assert [i for i in clean if i.startswith("mov    0x") and i.endswith("(%rbx),%rcx")] == [
        "mov    0x68(%rbx),%rcx", "mov    0x70(%rbx),%rcx", "mov    0x78(%rbx),%rcx"]
    assert sum(called(i) == "_Py_Dealloc" for i in clean if "# 0x" in i) == 2  # + 1 tail jump
    # the exception thrown there: its ThrowInfo and catchable types
    assert _pe_code(before, va + 0x18650, va + 0x18657)[0].endswith("# 0x180026c40")
    throw_info = pe_rva_offset(original, 0x26C40)
    assert struct.unpack_from("<I", original, throw_info + 12)[0] == 0x26C60
    assert _type_names(original, 0x26C60) == [".?AVfatal_error@pythonfmu@@", ".?AVruntime_error@std@@",
                                              ".?AVexception@std@@"]
    assert _type_names(shipped, 0x26C60) == [".?AVruntime_error@std@@", ".?AVexception@std@@"]
    # the constructor: r12 holds PyModule_GetDict's result, its Py_DECREF is jumped over
    get_dict = _pe_code(before, va + 0x17902, va + 0x1790B)
    assert called(get_dict[0]) == "PyModule_GetDict" and get_dict[1] == "mov    %rax,%r12"
    assert _pe_code(before, va + 0x1800F, va + 0x18014) == ["mov    0x68(%rsp),%r12"]
    decref = _pe_code(before, va + 0x18095, va + 0x180AF)
    assert decref[0] == "mov    (%r12),%eax" and called(decref[-1]) == "_Py_Dealloc"
    assert _pe_code(after, va + 0x18095, va + 0x18097) == ["jmp    0x1800180af"]


# -- failing calls ----------------------------------------------------------------------------
_FAILING_STEPS = """
    import json
    from fmu_driver import DrivenFmu
    from fmpy.fmi1 import FMICallException
    fmu = sys.argv[1]
    failing, clean = DrivenFmu(fmu, instance_name="failing"), DrivenFmu(fmu, instance_name="clean")
    outputs = [v.name for v in failing.md.modelVariables if v.causality == "output"]
    statuses, traces = [], {"failing": [], "clean": []}
    for k in range(3):
        for bad in (-1.0, 0.0, float("nan")):
            try:
                failing.step(k * 1e-3, bad)
                statuses.append("OK")
            except FMICallException as error:
                statuses.append(error.status)
        for name, driven in (("failing", failing), ("clean", clean)):
            driven.step(k * 1e-3, 1e-3)
            traces[name].append(driven.get_many(outputs))
    failing.close()
    clean.close()
    print(json.dumps({"statuses": statuses, "traces": traces}))
"""


@pytest.mark.parametrize("name", FMU_NAMES)
def test_failing_calls_return_error_and_the_instance_keeps_working(built: Path, name: str) -> None:
    """Nine rejected steps (size -1, 0, NaN) interleaved with three good ones: each returns
    fmi2Error (3), the good steps give bit for bit the outputs of an instance that never
    failed, and the host exits normally. With pythonfmu's binary as it ships every failure
    was fmi2Fatal and the third one crashed the host (segmentation fault)."""
    result = run_host(_FAILING_STEPS, str(fmu_path(built, name)))
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.splitlines()[-1])
    assert report["statuses"] == [3] * 9
    assert report["traces"]["failing"] == report["traces"]["clean"]
    assert result.stderr.count(f"{name} 'failing': communication step size") == 9


_HALF_DONE_STEP = """
    import json
    from fmu_driver import DrivenFmu
    from fmpy.fmi1 import FMICallException

    def step(driven, t):
        try:
            driven.step(t, 1e-3)
            return driven.get("theta")
        except FMICallException as error:
            return error.status

    failing, clean = DrivenFmu(sys.argv[1], instance_name="failing"), DrivenFmu(sys.argv[1])
    saved = failing.fmu.getFMUstate()
    failing.set("tau_ext", 1e308)  # finite, but the state overflows within the step
    report = {"failed": step(failing, 0.0)}
    failing.set("tau_ext", 0.0)
    report["refused"] = step(failing, 0.0)
    failing.fmu.setFMUstate(saved)
    report["restored"] = [step(failing, k * 1e-3) for k in range(3)]
    report["clean"] = [step(clean, k * 1e-3) for k in range(3)]
    failing.fmu.reset()
    failing.fmu.setupExperiment(startTime=0.0)
    failing.fmu.enterInitializationMode()
    failing.fmu.exitInitializationMode()
    report["reset"] = [step(failing, k * 1e-3) for k in range(3)]
    failing.close()
    clean.close()
    print(json.dumps(report))
"""


def test_a_step_that_fails_half_way_is_refused_until_a_state_is_restored(built: Path) -> None:
    """A plant step whose state overflows (tau_ext = 1e308, added after the saturation) fails
    with fmi2Error; the state may be half-updated, so the next doStep is refused (fmi2Error,
    saying why) until fmi2SetFMUstate or fmi2Reset, after which the instance steps exactly as
    one that never failed."""
    result = run_host(_HALF_DONE_STEP, str(fmu_path(built, "FlexibleLinkPlant")))
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.splitlines()[-1])
    assert report["failed"] == 3 and report["refused"] == 3
    assert report["restored"] == report["clean"] == report["reset"]
    assert all(isinstance(theta, float) for theta in report["clean"])
    assert ("FlexibleLinkPlant 'failing': doStep refused until fmi2SetFMUstate or fmi2Reset, "
            "after: step from t = 0.0 s failed") in result.stderr


# -- several builds in one process ------------------------------------------------------------
_TWO_BUILDS = """
    import json
    from fmu_driver import DrivenFmu
    first, second = sys.argv[1], sys.argv[2]
    values = []
    for fmu in (first, second, first):
        driven = DrivenFmu(fmu)
        driven.step(0.0, 0.25)
        values.append(driven.get("r"))
        driven.close()
    modules = sorted(m for m in sys.modules
                     if m.startswith(("reference_trajectories", "pythonfmu_b")) and "." not in m)
    resources = [p for p in sys.path if p.endswith("resources")]
    print(json.dumps({"r": values, "modules": modules, "resources_on_sys_path": resources}))
"""

_SHIFTED_REFERENCE = """

_unshifted_reference = reference


def reference(t, p):
    r, dr, ddr = _unshifted_reference(t, p)
    return r + 1.0, dr, ddr
"""


def test_two_builds_in_one_process_each_run_their_own_code(built: Path, tmp_path: Path) -> None:
    """A second build of the reference generator whose pure module shifts r by 1: loaded in
    the same process after the first build, it runs its own module (r + 1), and the first
    build, instantiated again, still its own. Without per-build module names the second build
    ran the first build's module (r unchanged). Each build also has its own copy of pythonfmu's
    Python package. No resources folder is left on sys.path."""
    sources = tmp_path / "fmus"
    shutil.copytree(REPO_ROOT / "fmus", sources)
    with (sources / "reference" / "reference_trajectories.py").open("a") as module:
        module.write(_SHIFTED_REFERENCE)
    build = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(f"""
            from pathlib import Path
            import flexcosim.packaging.fmus as build
            build.FMU_SOURCES = Path({str(sources)!r})
            spec = next(s for s in build.FMU_SPECS if s.model_name == "ReferenceGenerator")
            build.build_fmu(spec, Path({str(tmp_path / 'shifted')!r}))
        """)], capture_output=True, text=True, cwd=REPO_ROOT, timeout=300)
    assert build.returncode == 0, build.stderr
    result = run_host(_TWO_BUILDS, str(fmu_path(built, "ReferenceGenerator")),
                      str(tmp_path / "shifted" / "ReferenceGenerator.fmu"))
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.splitlines()[-1])
    first, second, first_again = report["r"]
    assert second == first + 1.0 and first_again == first
    assert [m.split("_b")[0] for m in report["modules"]] == ["pythonfmu"] * 2 + ["reference_trajectories"] * 2
    assert report["resources_on_sys_path"] == []


def test_rename_imports() -> None:
    source = textwrap.dedent("""
        import a
        import a as x
        from a import f, g
        from a.sub import h
        import math
        from b.c import d
        def f():
            import a
    """)
    assert rename_imports(source, {"a": "a_b1"}) == textwrap.dedent("""
        import a_b1 as a
        import a_b1 as x
        from a_b1 import f, g
        from a_b1.sub import h
        import math
        from b.c import d
        def f():
            import a_b1 as a
    """)
    for refused in ("import a, math\n", "from a import (f,\n    g)\n", "import a.sub\n"):
        with pytest.raises(PatchError, match="one module per import statement, on one line"):
            rename_imports(refused, {"a": "a_b1"})


# -- memory -----------------------------------------------------------------------------------
_CYCLES = """
    import gc
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    def rss_bytes():
        with open("/proc/self/status") as status:
            return next(int(l.split()[1]) * 1024 for l in status if l.startswith("VmRSS"))

    md = read_model_description(sys.argv[1])
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="cycled")

    def cycle():
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(0.0, 1e-3)
        slave.terminate()
        slave.freeInstance()

    for _ in range(100):  # warm-up: caches, the allocator's arenas
        cycle()
    gc.collect()
    before = rss_bytes()
    for _ in range(1000):
        cycle()
    gc.collect()
    print(rss_bytes() - before)
"""

#: Measured (RSS growth over 1,000 cycles after 100 warm-up cycles): 1.4-2.2 MB with the
#: build's entry module and patched binary, 14-24 MB before (pythonfmu kept a new copy of the
#: adapter class at every instantiate). What remains is what pythonfmu's binary leaks itself
#: (docs/hosting.md): a list and two strings per base class of the adapter per instantiate.
RSS_GROWTH_BOUND = 5 * 2**20


@pytest.mark.parametrize("name", FMU_NAMES)
def test_instantiate_free_cycles_retain_little_memory(built: Path, name: str) -> None:
    result = run_host(_CYCLES, str(fmu_path(built, name)))
    assert result.returncode == 0, result.stderr[-2000:]
    growth = int(result.stdout.split()[-1])
    assert growth < RSS_GROWTH_BOUND, f"{name}: RSS grew by {growth} bytes over 1,000 cycles"


# -- Python versions --------------------------------------------------------------------------
#: A host on the standard library alone (ctypes), so that it runs in any Python 3: unpacks the
#: FMU, steps it 100 times, has one step refused, steps once more and prints the outputs.
STDLIB_HOST = r'''
import ctypes, pathlib, sys, tempfile, zipfile
import xml.etree.ElementTree as ET
from ctypes import CFUNCTYPE, POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p

unzipped = pathlib.Path(tempfile.mkdtemp())
zipfile.ZipFile(sys.argv[1]).extractall(unzipped)
md = ET.parse(unzipped / "modelDescription.xml").getroot()
identifier = md.find("CoSimulation").get("modelIdentifier")
variables = list(md.find("ModelVariables"))
outputs = [v for v in variables if v.get("causality") == "output" and v.find("Real") is not None]
fmu = ctypes.CDLL(str(unzipped / "binaries" / "linux64" / (identifier + ".so")))
LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
ALLOCATE, FREE = CFUNCTYPE(c_void_p, c_size_t, c_size_t), CFUNCTYPE(None, c_void_p)


class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOCATE), ("freeMemory", FREE),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]


libc = ctypes.CDLL(None)
libc.calloc.restype, libc.calloc.argtypes = c_void_p, [c_size_t, c_size_t]
libc.free.argtypes = [c_void_p]
callbacks = Callbacks(LOGGER(lambda *message: None), ALLOCATE(libc.calloc), FREE(libc.free), None, None)
fmu.fmi2Instantiate.restype = c_void_p
fmu.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(Callbacks), c_int, c_int]
fmu.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
fmu.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
fmu.fmi2GetReal.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
for name in ("EnterInitializationMode", "ExitInitializationMode", "Terminate", "FreeInstance"):
    getattr(fmu, "fmi2" + name).argtypes = [c_void_p]
c = fmu.fmi2Instantiate(b"host", 1, md.get("guid").encode(), (unzipped / "resources").as_uri().encode(),
                        byref(callbacks), 0, 0)
assert c, "fmi2Instantiate failed"
statuses = [fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), fmu.fmi2EnterInitializationMode(c),
            fmu.fmi2ExitInitializationMode(c)]
statuses += [fmu.fmi2DoStep(c, k * 1e-3, 1e-3, 1) for k in range(100)]
assert statuses == [0] * 103, statuses
statuses = [fmu.fmi2DoStep(c, 0.1, -1.0, 1), fmu.fmi2DoStep(c, 0.1, 1e-3, 1)]
references = (c_uint * len(outputs))(*[int(v.get("valueReference")) for v in outputs])
values = (c_double * len(outputs))()
statuses.append(fmu.fmi2GetReal(c, references, len(outputs), values))
statuses.append(fmu.fmi2Terminate(c))
fmu.fmi2FreeInstance(c)
print(sys.version.split()[0], statuses, {v.get("name"): x for v, x in zip(outputs, values)})
'''


def interpreter(minor: int) -> str | None:
    """A working ``python3.<minor>`` on PATH or in pyenv's folder, if this machine has one."""
    candidates = [shutil.which(f"python3.{minor}")]
    candidates += sorted(str(p) for p in Path.home().glob(f".pyenv/versions/3.{minor}.*/bin/python3.{minor}"))
    for candidate in filter(None, candidates):
        if subprocess.run([candidate, "-c", "import ctypes"], capture_output=True).returncode == 0:
            return candidate
    return None


@pytest.mark.parametrize("minor", range(7, 14))
def test_fmus_run_in_every_python_from_3_7(built: Path, minor: int) -> None:
    """The FMUs run inside the host's interpreter: in each Python 3.7-3.13 found on this
    machine, the same outputs as in the test's own Python, to the bit, and the refused step
    returns fmi2Error. (Before the build left pythonfmu's builder out, Python 3.7 failed at
    fmi2Instantiate: ``from typing import Literal``.)"""
    python = interpreter(minor)
    if python is None:
        pytest.skip(f"no Python 3.{minor} on this machine")
    for name in FMU_NAMES:
        runs = [subprocess.run([exe, "-c", STDLIB_HOST, str(fmu_path(built, name))], capture_output=True,
                               text=True, timeout=120) for exe in (python, sys.executable)]
        for run in runs:
            assert run.returncode == 0, (name, run.stdout, run.stderr[-2000:])
        there, here = (run.stdout.split(" ", 1)[1] for run in runs)
        assert there == here and there.startswith("[3, 0, 0, 0] {"), (name, there, here)
