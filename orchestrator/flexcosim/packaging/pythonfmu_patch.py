"""What the build changes in the FMUs pythonfmu 0.7.0 writes, so that they hold in any host.

pythonfmu's C++ wrapper (its ``pythonfmu-export`` library, shipped as each FMU's binary) has
faults a host cannot work around; docs/hosting.md lists them with their measurements. The
build fixes them in the built archive:

- byte patches of the Linux binary, applied only to the exact binary they were verified on
  (its SHA-256): one release of the interpreter at exit instead of two, no release of the
  instance's Python objects when a call fails, fmi2Error instead of fmi2Fatal for a Python
  exception, no release of a borrowed reference at instantiate, no second log line
  ("Fatal py exception encountered: ...") after the glue's own, the log messages of a failed
  call flushed with no exception set (``LINUX64_PATCHES``); checks at fmi2Instantiate of the
  fmuType, the GUID and the resources URI, and at fmi2FreeInstance of the instance
  (``linux64_file_patches``: the GUID and model name are the FMU's own, so the patched
  binary is per FMU);
- the same fixes in the win64 binary (``WIN64_PATCHES``), checked by disassembly only;
- pythonfmu's build tools are left out (its builder needs Python 3.10; without it the FMUs
  run on Python 3.7 and later);
- the Python modules and packages shipped in ``resources/`` (pythonfmu's own included) get a
  suffix derived from their contents, so that two different builds of one FMU loaded in one
  process each run their own code (pythonfmu imports them into the host's single interpreter
  by name), and the module pythonfmu executes at every instantiate only imports the adapter.
"""

from __future__ import annotations

import ast
import hashlib
import re
import struct
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass


class PatchError(RuntimeError):
    """The binary or the sources are not what the patches were verified on."""


@dataclass(frozen=True)
class CodePatch:
    """Bytes replaced at ``offset`` bytes into the code of ELF symbol ``symbol``."""

    symbol: bytes
    offset: int
    original: bytes
    replacement: bytes


#: SHA-256 of libpythonfmu-export.so in the pythonfmu 0.7.0 wheel (linux64).
LINUX64_SHA256 = "4be156a552c16f30eb4395805c59855d8d4086056d0f165442565f6c5fbac0c9"

_HANDLE_PY_EXCEPTION = (b"_ZNK15PySlaveInstance19handle_py_exceptionERKNSt7__cxx1112basic_string"
                        b"IcSt11char_traitsIcESaIcEEE16PyGILState_STATE")

_PY_LOGGER_LOG = (b"_ZN9pythonfmu8PyLogger3logE10fmi2StatusRKNSt7__cxx1112basic_stringIcSt11char"
                  b"_traitsIcESaIcEEE")

_PY_SLAVE_INSTANCE_CONSTRUCTOR = (b"_ZZN15PySlaveInstanceC4EN9pythonfmu8fmu_dataEENKUl16PyGILState_STATE"
                                  b"E_clES2_")

LINUX64_PATCHES: tuple[CodePatch, ...] = (
    # At exit (or dlclose) the static destructor releases the shared_ptr holding the
    # interpreter state, then the ELF fini function finalizePythonInterpreter releases it
    # again: valgrind shows "Invalid read of size 4 ... inside a block of size 128 free'd",
    # and hosts aborted at exit ("corrupted double-linked list"). endbr64; ret leaves the one
    # correct release (the endbr64 landing pad stays: _dl_fini calls it indirectly).
    CodePatch(b"finalizePythonInterpreter", 0, bytes.fromhex("f30f1efa55"),
              bytes.fromhex("f30f1efac3")),
    # handle_py_exception, on every Python exception, inlines cleanPyObject(): Py_XDECREF of
    # the instance's class, instance and log queue, without clearing the pointers. The
    # instance then runs on released objects and the third failing call crashed the host
    # (gdb: PyObject_GetAttr on the freed log queue in clearLogBuffer). mov 0x68(%r13),%rdi
    # at +0x9c, the first of the three releases, becomes jmp +0xea (past the third) and a
    # 2-byte nop; the log messages are still flushed and the buffers of strings still freed
    # first. The objects are released once, by the destructor at fmi2FreeInstance.
    CodePatch(_HANDLE_PY_EXCEPTION, 0x9C, bytes.fromhex("498b7d68"), bytes.fromhex("eb4c6690")),
    # The exception it throws, a pythonfmu::fatal_error, is caught by every fmi2 function as
    # fmi2Fatal ("irreparably corrupted for all instances"). With the instance intact it is
    # an fmi2Error of this instance: __cxa_throw's type argument (mov GOT(typeinfo for
    # fatal_error),%rsi at +0x370, next instruction at vaddr 0x34397) now loads the
    # relocated base-class pointer of that typeinfo (vaddr 0x443d8, R_X86_64_64 against
    # typeinfo for std::runtime_error), so the functions' catch (std::exception&) clause
    # logs the message at fmi2Error and returns fmi2Error. The thrown object is unchanged.
    CodePatch(_HANDLE_PY_EXCEPTION, 0x370, bytes.fromhex("488b35b9070100"),
              bytes.fromhex("488b35") + struct.pack("<i", 0x443D8 - 0x34397)),
    # The constructor (findClass, inlined) ends with Py_DECREF of the module's dictionary,
    # a borrowed reference (PyModule_GetDict): every fmi2Instantiate takes one reference the
    # module never gave, and once the entry module defines nothing (see entry_module) the
    # dictionary is freed after a few instances and the host crashes. mov -0x758(%rbp),%rcx at
    # +0x1153, the start of that Py_DECREF, becomes jmp +0x116b (past it) and a 5-byte nop.
    CodePatch(_PY_SLAVE_INSTANCE_CONSTRUCTOR, 0x1153, bytes.fromhex("488b8da8f8ffff"),
              bytes.fromhex("eb160f1f440000")),
    # After a Python exception every fmi2 function logs, at fmi2Error with no category, the
    # message handle_py_exception built: "Fatal py exception encountered: [doStep]
    # PyObject_CallMethod" and, when the glue has logged its own line (the flush of that line
    # before PyErr_Fetch loses the exception), "unknown error": a second line after the one
    # that names the reason. PyLogger::log(status, message), the logger of those functions
    # (called through the PLT), now skips a message that ends with "unknown error"; any other
    # (an exception raised before the glue ran, "FMI function not supported") still shows.
    # Its test of the logging flag, cmpb $0x0,0x8(%rdi), and the movb $0x0,0x10(%rsp) after
    # it become a call of the filter below and mov %al,0x10(%rsp) (eax is 0 there and after).
    CodePatch(_PY_LOGGER_LOG, 0x27, bytes.fromhex("807f0800c644241000"),
              bytes.fromhex("e8") + struct.pack("<i", 0x2F7E8 - 0x1C2EC) + bytes.fromhex("88442410")),
    # The filter, in the dead code of finalizePythonInterpreter after its patched ret (+8,
    # vaddr 0x2f7e8): mov 0x8(%rdx),%rcx (the size); cmp $8,%rcx; jb +0x17; mov (%rdx),%rax;
    # mov -0x8(%rax,%rcx),%rax (the last 8 bytes); movabs $"wn error",%rcx; cmp %rcx,%rax;
    # je +4; cmpb $0x0,0x8(%rdi); mov $0,%eax; ret. ZF set (that ending, or logging off)
    # makes the caller's je skip the message; rcx is free there.
    # fmi2Instantiate first runs the checks of INSTANCE_CHECKS (fmuType, GUID), which then
    # call the check of fmuResourceLocation (RESOURCES_CHECK, below): push %r15; push %r14;
    # push %r13 after its endbr64 become jmp to the checks and a nop; the resources check does
    # the three pushes before it jumps back (+0xa), or returns NULL.
    CodePatch(b"fmi2Instantiate", 4, bytes.fromhex("415741564155"),
              bytes.fromhex("e9") + struct.pack("<i", 0x38CC0 - 0x1A869) + bytes.fromhex("90")),
    # fmi2FreeInstance first runs INSTANCE_CHECKS' free_instance (NULL, a freed instance or
    # another FMU's told and ignored): test %rdi,%rdi; je +0xf0 become jmp there and 4 nops.
    CodePatch(b"fmi2FreeInstance", 4, bytes.fromhex("4885ff0f84e3000000"),
              bytes.fromhex("e9") + struct.pack("<i", 0x38E2A - 0x17AF9) + bytes.fromhex("0f1f4000")),
    # handle_py_exception flushed the log messages (to the host's logger) with the Python
    # exception still set, then fetched it: the call of clearLogBuffer at +0x69 now calls
    # INSTANCE_CHECKS' flush (PyErr_Fetch into the same three slots, then clearLogBuffer),
    # and the PyErr_Fetch at +0x101 becomes a 5-byte nop.
    CodePatch(_HANDLE_PY_EXCEPTION, 0x69, bytes.fromhex("e83206feff"),
              bytes.fromhex("e8") + struct.pack("<i", 0x38E8B - 0x3408E)),
    CodePatch(_HANDLE_PY_EXCEPTION, 0x101, bytes.fromhex("e8ba0afeff"), bytes.fromhex("0f1f440000")),
    CodePatch(b"finalizePythonInterpreter", 8,
              bytes.fromhex("c0534883ec08488b2d736401000f2905646401004885ed741a488b1d0856010080"
                            "3b0074538b45088d50ff"),
              bytes.fromhex("488b4a08" "4883f908" "7217" "488b02" "488b4408f8" "48b9")
              + b"wn error" + bytes.fromhex("4839c8" "7404" "807f0800" "b800000000" "c3")),
)


@dataclass(frozen=True)
class FilePatch:
    """Bytes replaced at file offset ``offset``, where there is no symbol: a program header
    field, code in the padding of the executable segment."""

    offset: int
    original: bytes
    replacement: bytes
    what: str


#: The check of fmuResourceLocation (flexcosim/packaging/pythonfmu_resources_check.S, assembled),
#: with the rel32 of its jump back into fmi2Instantiate left 0 here.
_RESOURCES_CHECK_CODE = bytes.fromhex(
    "4885c90f848e0000004989ca80392f741d488d05f6000000440fb6184585db740d45381a757148ffc049ffc2"
    "ebea4c89d0440fb6184585db740b4183fb25744c48ffc0ebec57565251415041514c89d7be00000100b80200"
    "00000f054885c0781e504889c7488d35aa00000031d2b80d0100000f055f50b8030000000f05584159415859"
    "5a5e5f4885c0750b415741564155e900000000574150b801000000bf02000000488d358a000000ba62000000"
    "0f05b801000000bf02000000488d35d5000000ba010000000f0541585f837c24080074374d85c07432498b00"
    "4885c0742a4883ec084889fe498b7820ba03000000488d0d2e0000004c8d05360000004989c331c041ffd348"
    "83c40831c0c366696c653a2f2f00736c6176656d6f64756c652e747874006c6f675374617475734572726f72"
    "00666d6932496e7374616e74696174653a20666d755265736f757263654c6f636174696f6e206973206e6f74"
    "207468652066696c653a2f2f20555249206f662074686520756e7a697070656420464d552773207265736f75"
    "7263657320666f6c646572000a")

#: Where it goes: the zero padding after the executable segment (file offset == vaddr there;
#: the segment ends at 0x38b19 and the next one starts at 0x39000).
RESOURCES_CHECK_AT = 0x38B20
_SEGMENT_END = 0x38B19 - 0x13000  # p_filesz = p_memsz of the R E segment as shipped
_JUMP_BACK = _RESOURCES_CHECK_CODE.index(bytes.fromhex("e900000000"))
RESOURCES_CHECK = (_RESOURCES_CHECK_CODE[:_JUMP_BACK + 1]
                   + struct.pack("<i", 0x1A86A - (RESOURCES_CHECK_AT + _JUMP_BACK + 5))
                   + _RESOURCES_CHECK_CODE[_JUMP_BACK + 5:])

#: The checks at fmi2Instantiate and fmi2FreeInstance and the flush of handle_py_exception
#: (flexcosim/packaging/pythonfmu_instance_checks.S: its .text linked at INSTANCE_CHECKS_AT, right
#: after the resources check; the calls and jumps into pythonfmu's code are resolved there).
INSTANCE_CHECKS = bytes.fromhex(
    "488d05c99a000083fe01754c4885d2741d4c8d15b49b00004989d3410fb603413802752d49ffc249ffc385c0"
    "75ed538b4424104883ec0850e823feffff4883c4104885c074098b1d7c9b000089580c5bc3488d05a99a0000"
    "5355415441554881ec080c00004889c5488d1d109b00004885ff480f45df4d89c4448bac24300c00004889e7"
    "488d9424f003000031c9488d35779b0000e8ab000000488d35a99a0000e89f0000004889dee897000000488d"
    "35989a0000e88b0000004889eee883000000c6070a4889fd488d57014829e24889e6bf02000000b801000000"
    "0f05c64500004585ed744e4d85e4744949833c24007442488dbc2400040000488d9424f00b0000b901000000"
    "4889e6e835000000c60700498b7c24204889deba03000000488d0d2a9a00004c8d84240004000031c041ff14"
    "244881c4080c0000415d415c5d5b31c0c30fb60685c0741d4839d7731885c9740a83f8257505880748ffc788"
    "0748ffc748ffc6ebdcc3488d350f9a00004885ff741e488d35179a00008b05459a000039470c750cc7470c00"
    "000000e9a9ecfdff56488d35709a0000e80d000000488d35b8990000e8010000005e4889f2803a00740548ff"
    "c2ebf64829f2bf02000000b8010000000f05c3534889fb488d7c2438488d742440488d542448e83dbdfdff48"
    "89dfe815b8fdff488b8398000000483b83a00000007451488b4424384885c07447488b401848b9466d694361"
    "6c6c45483908753481780872726f72752b80780c007525488b7c244048c7442440000000004885ff74128b07"
    "85c0780c83e80189077505e814b6fdff5bc3")
INSTANCE_CHECKS_AT = 0x38CC0
_NEW_SEGMENT_END = INSTANCE_CHECKS_AT + len(INSTANCE_CHECKS) - 0x13000

#: Their messages (the .rodata of that file, linked at INSTANCE_DATA_AT: the padding after the
#: read-only segment, which ends at 0x42787 in the page that ends at 0x43000), followed by the
#: FMU's own data, ``instance_data``: a tag (4 bytes), its GUID (64 bytes), its model name.
INSTANCE_MESSAGES = (
    b"fmi2Instantiate: only co-simulation is supported\0"
    b"fmi2Instantiate: the GUID does not match this FMU's modelDescription.xml\0"
    b" '\0': \0logStatusError\0: fmi2FreeInstance called with \0"
    b"no instance (NULL)\n\0an instance that is freed or not one of this FMU\n\0\0\0")
INSTANCE_DATA_AT = 0x42790
_GUID_SPACE = 64
_READ_ONLY_END = 0x42787 - 0x39000  # p_filesz = p_memsz of the R segment after .text, as shipped
_READ_ONLY_PAGE_END = 0x43000


def instance_tag(guid: str) -> bytes:
    """The 4 bytes marking a live instance of the FMU with ``guid`` (never 0: a freed one)."""
    tag = hashlib.sha256(guid.encode("utf-8")).digest()[:4]
    return tag if tag != bytes(4) else b"\1\0\0\0"


def instance_data(model_name: str, guid: str) -> bytes:
    """INSTANCE_MESSAGES and the FMU's tag, GUID and model name (NUL-terminated), as the code
    of INSTANCE_CHECKS reads them."""
    guid_bytes, name = guid.encode("utf-8"), model_name.encode("utf-8")
    if len(guid_bytes) >= _GUID_SPACE or b"\0" in guid_bytes + name:
        raise PatchError(f"GUID {guid!r}: at most {_GUID_SPACE - 1} bytes, no NUL")
    data = (INSTANCE_MESSAGES + instance_tag(guid) + guid_bytes.ljust(_GUID_SPACE, b"\0")
            + name + b"\0")
    if INSTANCE_DATA_AT + len(data) > _READ_ONLY_PAGE_END:
        raise PatchError(f"model name {model_name!r} too long for the padding it goes into")
    return data


def _segment_patches(data_size: int) -> tuple[FilePatch, ...]:
    """The executable segment grown over the checks (p_filesz and p_memsz of the second program
    header, at 64 + 56 + 32 and + 40) and the read-only one over their data (third header,
    64 + 2 x 56 + 32 and + 40), so that the loader maps them as what they are. Both stay in
    the pages they were mapped in: nothing else moves."""
    new_read_only_end = INSTANCE_DATA_AT + data_size - 0x39000
    return (
        FilePatch(152, struct.pack("<Q", _SEGMENT_END), struct.pack("<Q", _NEW_SEGMENT_END),
                  "p_filesz of the executable segment"),
        FilePatch(160, struct.pack("<Q", _SEGMENT_END), struct.pack("<Q", _NEW_SEGMENT_END),
                  "p_memsz of the executable segment"),
        FilePatch(208, struct.pack("<Q", _READ_ONLY_END), struct.pack("<Q", new_read_only_end),
                  "p_filesz of the read-only segment"),
        FilePatch(216, struct.pack("<Q", _READ_ONLY_END), struct.pack("<Q", new_read_only_end),
                  "p_memsz of the read-only segment"),
    )


def linux64_file_patches(model_name: str, guid: str) -> tuple[FilePatch, ...]:
    """The patches without a symbol for the FMU ``model_name`` with ``guid``: the segments
    grown, the resources check, INSTANCE_CHECKS and ``instance_data``."""
    data = instance_data(model_name, guid)
    return (*_segment_patches(len(data)),
            FilePatch(RESOURCES_CHECK_AT, bytes(len(RESOURCES_CHECK)), RESOURCES_CHECK,
                      "the resources check"),
            FilePatch(INSTANCE_CHECKS_AT, bytes(len(INSTANCE_CHECKS)), INSTANCE_CHECKS,
                      "the instance checks"),
            FilePatch(INSTANCE_DATA_AT, bytes(len(data)), data, "the instance checks' data"))


def elf_symbol_offset(image: bytes, name: bytes) -> int:
    """File offset of the code of symbol ``name`` in a 64-bit little-endian ELF image."""
    if image[:4] != b"\x7fELF" or image[4] != 2 or image[5] != 1:
        raise PatchError("not a 64-bit little-endian ELF file")
    (section_table,) = struct.unpack_from("<Q", image, 0x28)
    entry_size, count, _ = struct.unpack_from("<HHH", image, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", image, section_table + i * entry_size)
                for i in range(count)]
    for _, kind, _, _, offset, size, link, _, _, sym_size in sections:
        if kind not in (2, 11):  # SHT_SYMTAB, SHT_DYNSYM
            continue
        strings = sections[link][4]
        for j in range(size // sym_size):
            st_name, _, _, st_shndx, st_value, _ = struct.unpack_from(
                "<IBBHQQ", image, offset + j * sym_size)
            start = strings + st_name
            if image[start:image.index(b"\0", start)] == name and st_value and st_shndx:
                home = sections[st_shndx]
                return st_value - home[3] + home[4]
    raise PatchError(f"symbol {name.decode()} not found")


def _patched(image: bytes, platform: str, verified_digest: str,
             places: list[tuple[int, bytes, bytes, str]]) -> bytes:
    """``image`` with each (file offset, original, replacement, name) of ``places`` replaced,
    if it is the binary they were made for (its SHA-256) and each place holds the original."""
    digest = hashlib.sha256(image).hexdigest()
    if digest != verified_digest:
        raise PatchError(f"pythonfmu's {platform} binary has SHA-256 {digest}, the patches were "
                         f"made for {verified_digest} (pythonfmu 0.7.0): pythonfmu changed?")
    patched = bytearray(image)
    for at, original, replacement, name in places:
        if image[at:at + len(original)] != original:
            raise PatchError(f"unexpected bytes at {name} of the {platform} binary")
        patched[at:at + len(replacement)] = replacement
    return bytes(patched)


def patch_pythonfmu_binary(image: bytes, model_name: str, guid: str) -> bytes:
    """pythonfmu 0.7.0's Linux binary with ``LINUX64_PATCHES`` and ``linux64_file_patches``
    applied (see their comments), for the FMU ``model_name`` whose modelDescription.xml
    declares ``guid``.

    Refuses any other binary: the patches are byte-exact and were verified, with objdump and
    by running the FMUs, on this one only.
    """
    return _patched(image, "linux64", LINUX64_SHA256, [
        *[(elf_symbol_offset(image, p.symbol) + p.offset, p.original, p.replacement,
           f"{p.symbol.decode()}+{p.offset:#x}") for p in LINUX64_PATCHES],
        *[(p.offset, p.original, p.replacement, p.what)
          for p in linux64_file_patches(model_name, guid)]])


# -- win64 ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ImagePatch:
    """Bytes replaced at relative virtual address ``rva`` of a PE image."""

    rva: int
    original: bytes
    replacement: bytes


#: SHA-256 of pythonfmu-export.dll in the pythonfmu 0.7.0 wheel (win64, built with MSVC).
WIN64_SHA256 = "24de3fd7a3a18eae5e9106f42924a146eeed7ae7234a6d34f6f5fdae62e65a6e"

#: The same faults fixed the same way, found without symbols (the DLL has none) from the
#: references to the message string, the imports and the RTTI, and checked with objdump
#: (tests/build/test_pythonfmu_patch.py); there is no Windows here, so they were never executed.
#: The double release at exit has no counterpart: DllMain's finalizePythonInterpreter runs
#: before the C runtime's static destructors, which then find the pointer already null.
WIN64_PATCHES: tuple[ImagePatch, ...] = (
    # handle_py_exception (the function referencing "Fatal py exception encountered: ")
    # calls cleanPyObject (0x16a30: clearLogBuffer, clearLogStrBuffer, clearStrBuffer, then
    # Py_DECREF of the class, instance and log queue at this+0x68/0x70/0x78); the call now goes
    # to clearLogBuffer itself (0x16ab0, which clears the log strings first).
    ImagePatch(0x1852F, bytes.fromhex("e8fce4ffff"), bytes.fromhex("e87ce5ffff")),
    # The catchable-type array of the ThrowInfo thrown there (0x26c40, the only user of the
    # array): fatal_error, runtime_error, exception becomes runtime_error, exception, so that
    # catch (const fatal_error&) no longer matches and catch (const std::exception&) returns
    # fmi2Error, as the Linux binary's patch does.
    ImagePatch(0x26C60, bytes.fromhex("03000000806c0200806b0200686a0200"),
               bytes.fromhex("02000000806b0200686a0200686a0200")),
    # The constructor's Py_DECREF of the borrowed module dictionary (r12, PyModule_GetDict's
    # result, released after pCode, pLocals and pyModule): mov (%r12),%eax becomes jmp past it.
    ImagePatch(0x18095, bytes.fromhex("418b0424"), bytes.fromhex("eb186690")),
)


def pe_rva_offset(image: bytes, rva: int) -> int:
    """File offset of relative virtual address ``rva`` in a PE image."""
    if image[:2] != b"MZ":
        raise PatchError("not a PE file")
    (header,) = struct.unpack_from("<I", image, 0x3C)
    count, = struct.unpack_from("<H", image, header + 6)
    optional_size, = struct.unpack_from("<H", image, header + 20)
    for i in range(count):
        at = header + 24 + optional_size + 40 * i
        virtual_size, address, raw_size, raw_offset = struct.unpack_from("<IIII", image, at + 8)
        if address <= rva < address + max(virtual_size, raw_size):
            return raw_offset + rva - address
    raise PatchError(f"RVA {rva:#x} is in no section")


def patch_pythonfmu_win64_binary(image: bytes) -> bytes:
    """pythonfmu 0.7.0's win64 binary with ``WIN64_PATCHES`` applied; any other is refused."""
    return _patched(image, "win64", WIN64_SHA256, [
        (pe_rva_offset(image, p.rva), p.original, p.replacement, f"RVA {p.rva:#x}")
        for p in WIN64_PATCHES])


# -- per-build module names ----------------------------------------------------------------
def _top_level_names(entries: list[str]) -> list[str]:
    """The modules (resources/X.py) and packages (resources/X/__init__.py) shipped in resources/."""
    found = re.findall(r"^resources/([A-Za-z_]\w*)(?:\.py|/__init__\.py)$", "\n".join(entries), re.M)
    return sorted(found)


def _top_level_of(name: str) -> str | None:
    """The top-level module or package entry ``name`` belongs to, if it is Python in resources/."""
    match = re.fullmatch(r"resources/([A-Za-z_]\w*)(\.py|/.*)", name)
    return match.group(1) if match else None


def _renamed_entry(name: str, renamed: dict[str, str]) -> str:
    """Entry ``name`` with its top-level module or package renamed (other entries unchanged)."""
    top = _top_level_of(name)
    if top not in renamed:
        return name
    return f"resources/{renamed[top]}{name[len('resources/') + len(top):]}"


def build_suffix(sources: dict[str, bytes]) -> str:
    """``_b`` and 10 hex digits of the SHA-256 of the shipped sources (names and contents)."""
    digest = hashlib.sha256()
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name] + b"\0")
    return "_b" + digest.hexdigest()[:10]


def rename_imports(source: str, renamed: dict[str, str]) -> str:
    """``source`` with every absolute import of a module or package in ``renamed`` (top-level
    names) using its new name.

    ``import a`` becomes ``import a_b123 as a`` and ``import a as x`` ``import a_b123 as x``,
    so the code that uses the module is unchanged; ``from a import x`` becomes
    ``from a_b123 import x`` and ``from a.b import x`` ``from a_b123.b import x``. Only
    one-line imports of one module are rewritten; any other import of a renamed one is refused.
    """
    lines = source.splitlines(keepends=True)
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            target = [node.module] if node.module.split(".")[0] in renamed else []
        elif isinstance(node, ast.Import):
            target = [a.name for a in node.names] if any(
                a.name.split(".")[0] in renamed for a in node.names) else []
        else:
            continue
        if not target:
            continue
        if len(target) != 1 or node.end_lineno != node.lineno or (
                isinstance(node, ast.Import) and "." in target[0]):
            raise PatchError(f"line {node.lineno}: import of {', '.join(target)}: write one module "
                             "per import statement, on one line, with 'from' for a submodule")
        line = lines[node.lineno - 1]
        old = target[0].split(".")[0]
        new = renamed[old]
        if isinstance(node, ast.ImportFrom):
            line = re.sub(rf"\bfrom\s+{old}\b", f"from {new}", line, count=1)
        else:
            local = node.names[0].asname or old
            line = re.sub(rf"\bimport\s+{old}(\s+as\s+\w+)?", f"import {new} as {local}", line, count=1)
        lines[node.lineno - 1] = line
    return "".join(lines)


_ENTRY_MODULE = '''"""pythonfmu's entry module for this FMU, executed again at every fmi2Instantiate.

It only imports the adapter class, so that the re-execution defines no new class (see
flexcosim/packaging/pythonfmu_patch.py, entry_module).
"""

from {adapter} import {model_name}  # noqa: F401
'''


def entry_module(adapter: str, model_name: str) -> str:
    """The source of the module resources/slavemodule.txt names: it imports ``model_name``.

    At every fmi2Instantiate pythonfmu's binary executes that module's source again, in the
    module's namespace, and keeps a reference to every class it defines there (it never
    releases the lists it builds of their base classes): with the adapter itself as entry,
    every instantiate/free cycle retained a new copy of the adapter class, its functions and
    its variable table (14-24 KB measured). Importing the class from the cached adapter module
    defines no class; only the small lists and strings the binary leaks remain.
    """
    return _ENTRY_MODULE.format(adapter=adapter, model_name=model_name)


def version_module_names(entries: dict[str, bytes], model_name: str
                         ) -> tuple[dict[str, bytes], dict[str, str]]:
    """Rename the shipped modules and packages (pythonfmu's included) with ``build_suffix``,
    rewrite their imports of each other, and make resources/slavemodule.txt (the module
    pythonfmu's binary imports at instantiate) name a new ``entry_module`` that imports the
    adapter class. pythonfmu's binary calls the slave's methods by name only, so the FMU runs
    its own copy of pythonfmu's Python part, whatever pythonfmu the host has imported.

    Returns the new entries and the entry names added or renamed (old -> new).
    """
    names = _top_level_names(list(entries))
    suffix = build_suffix({n: p for n, p in entries.items() if _top_level_of(n) in names})
    renamed = {m: m + suffix for m in names}
    entry = f"flexcosim_entry_{model_name}{suffix}"
    result, moved = {}, {}
    for name, payload in entries.items():
        new_name = _renamed_entry(name, renamed)
        if new_name != name:
            moved[name] = new_name
            if new_name.endswith(".py"):
                payload = rename_imports(payload.decode("utf-8"), renamed).encode("utf-8")
            result[new_name] = payload
        elif name == "resources/slavemodule.txt":
            moved[name] = f"resources/{entry}.py"
            adapter = renamed[payload.decode("utf-8").strip()]
            result[moved[name]] = entry_module(adapter, model_name).encode("utf-8")
            result[name] = entry.encode("utf-8")
        else:
            result[name] = payload
    return result, moved


#: pythonfmu's build tools, shipped in resources/pythonfmu/ but never used inside an FMU; the
#: builder needs Python 3.10 (typing.Literal, ``X | Y`` annotations) and pythonfmu's
#: ``__init__`` imports it, so that no host older than 3.10 could instantiate the FMUs.
_BUILD_TOOLS = ("builder.py", "csvbuilder.py", "deploy.py", "__main__.py")
_IMPORT_OF_BUILDER = b"from .builder import FmuBuilder\n"


def without_build_tools(entries: dict[str, bytes]) -> dict[str, bytes]:
    """``entries`` without pythonfmu's build tools and without their import in its __init__."""
    init = "resources/pythonfmu/__init__.py"
    if entries[init].count(_IMPORT_OF_BUILDER) != 1:
        raise PatchError(f"{init} does not import the builder as pythonfmu 0.7.0 does")
    kept = {name: payload for name, payload in entries.items()
            if name not in {f"resources/pythonfmu/{tool}" for tool in _BUILD_TOOLS}}
    kept[init] = entries[init].replace(_IMPORT_OF_BUILDER, b"")
    return kept


def patch_fmu_entries(entries: list[tuple[zipfile.ZipInfo, bytes]], model_name: str
                      ) -> list[tuple[zipfile.ZipInfo, bytes]]:
    """The entries of a pythonfmu-built FMU as the build ships them (see the module's doc)."""
    kept = {info.filename: payload for info, payload in entries}
    linux, windows = f"binaries/linux64/{model_name}.so", f"binaries/win64/{model_name}.dll"
    guid = ET.fromstring(kept["modelDescription.xml"]).get("guid")
    kept[linux] = patch_pythonfmu_binary(kept[linux], model_name, guid)
    kept[windows] = patch_pythonfmu_win64_binary(kept[windows])
    versioned, moved = version_module_names(without_build_tools(kept), model_name)
    result = []
    for info, _ in entries:
        for name in (moved.get(info.filename), info.filename):
            if name in versioned:
                result.append((zipfile.ZipInfo(name, info.date_time), versioned.pop(name)))
    return result
