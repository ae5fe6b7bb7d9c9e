"""The host's C compiler: find it, build the exported sources, measure them.

Used for the export's figures (the compiled object's size, the per-step cost on this machine,
the test vectors run in C) and by the tests (a shared library for software in the loop). Every
build is ISO C99 (``-std=c99``), so the compiler contracts no multiply-add the Python code does
not, and warnings are errors.
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
from pathlib import Path

CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")
SOURCES = ("ballplate_controller.c", "ballplate_params.c")


class BuildFailed(RuntimeError):
    """The compiler rejected the exported sources (a bug of the export: the output says why)."""


def find_compiler() -> str | None:
    """``$CC``, else the first of cc, gcc, clang on the PATH; None when there is none."""
    env = os.environ.get("CC")
    if env and shutil.which(env):
        return shutil.which(env)
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _run(cmd: list[str], cwd: Path) -> str:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildFailed(f"{' '.join(cmd)}: {res.stderr.strip() or res.stdout.strip()}")
    return res.stdout


def shared_library(src: Path, out: Path, cc: str | None = None) -> Path:
    """Build the exported controller in ``src`` as a shared library ``out`` (-O2 -shared -fPIC)."""
    cc = cc or find_compiler()
    if cc is None:
        raise BuildFailed("no C compiler found (set CC or install cc)")
    src, out = Path(src).resolve(), Path(out).resolve()
    _run([cc, *CFLAGS, "-shared", "-fPIC", "-o", str(out), *SOURCES, "-lm"], src)
    return out


def executable(src: Path, main: str, out: Path, cc: str | None = None, extra_include: Path | None = None) -> Path:
    """Build the program ``main`` (a .c file) with the exported controller in ``src``."""
    cc = cc or find_compiler()
    src = Path(src).resolve()
    inc = ["-I", str(src)] + (["-I", str(extra_include)] if extra_include else [])
    _run([cc, *CFLAGS, *inc, "-o", str(out), main, *(str(src / s) for s in SOURCES), "-lm"], src)
    return out


def object_sizes(src: Path, workdir: Path, cc: str | None = None) -> dict[str, int]:
    """Section sizes [bytes] of the exported controller compiled for this host (-O2, no unwind
    tables): ``code`` (.text), ``const`` (.rodata), ``data`` (.data) and ``bss`` (.bss)."""
    cc = cc or find_compiler()
    src = Path(src).resolve()
    sizes = {"code": 0, "const": 0, "data": 0, "bss": 0}
    for s in SOURCES:
        obj = workdir / (Path(s).stem + ".o")
        _run([cc, *CFLAGS, "-fno-asynchronous-unwind-tables", "-fno-unwind-tables", "-c",
              "-o", str(obj), str(src / s)], src)
        for name, size in elf_sections(obj.read_bytes()):
            for prefix, key in ((".text", "code"), (".rodata", "const"), (".data", "data"), (".bss", "bss")):
                if name == prefix or name.startswith(prefix + "."):
                    sizes[key] += size
    return sizes


def elf_sections(blob: bytes) -> list[tuple[str, int]]:
    """(name, size) of every section of an ELF object (32 or 64 bit, either byte order)."""
    if blob[:4] != b"\x7fELF":
        raise BuildFailed("the compiler's object file is not ELF; its size cannot be read")
    is64 = blob[4] == 2
    end = "<" if blob[5] == 1 else ">"
    if is64:
        shoff, = struct.unpack_from(end + "Q", blob, 0x28)
        shentsize, shnum, shstrndx = struct.unpack_from(end + "HHH", blob, 0x3A)
    else:
        shoff, = struct.unpack_from(end + "I", blob, 0x20)
        shentsize, shnum, shstrndx = struct.unpack_from(end + "HHH", blob, 0x2E)

    def header(i):
        o = shoff + i * shentsize
        if is64:
            name, _type, _flags, _addr, offset, size = struct.unpack_from(end + "IIQQQQ", blob, o)
        else:
            name, _type, _flags, _addr, offset, size = struct.unpack_from(end + "IIIIII", blob, o)
        return name, offset, size

    _, str_off, str_size = header(shstrndx)
    names = blob[str_off:str_off + str_size]
    out = []
    for i in range(shnum):
        name, _, size = header(i)
        out.append((names[name:names.index(b"\0", name)].decode(), int(size)))
    return out


BENCH_C = r"""
#include <stdio.h>
#include <time.h>

#include "ballplate_controller.h"
#include "test_vectors.h"

int main(void)
{
    double u[2], sink = 0;
    long i, r, reps = 1, steps;
    clock_t c0, c1;
    for (;;) { /* repeat the vectors until the run lasts at least 0.2 s */
        c0 = clock();
        for (r = 0; r < reps; ++r) {
            bp_init();
            for (i = 0; i < BP_TV_N; ++i) {
                bp_step(bp_tv_measurement[i], bp_tv_t[i], u);
                sink += u[0] + u[1];
            }
        }
        c1 = clock();
        if ((double)(c1 - c0) / CLOCKS_PER_SEC >= 0.2 || reps > (1L << 24))
            break;
        reps *= 4;
    }
    steps = reps * BP_TV_N;
    printf("%.6g %ld %g\n", 1e9 * (double)(c1 - c0) / CLOCKS_PER_SEC / (double)steps, steps, sink);
    return 0;
}
"""


def step_cost(src: Path, workdir: Path, cc: str | None = None) -> float:
    """Mean wall time of one ``bp_step`` [ns] on this machine (-O2), over the test vectors."""
    main = workdir / "bench.c"
    main.write_text(BENCH_C)
    exe = executable(src, str(main), workdir / "bench", cc)
    return float(_run([str(exe)], workdir).split()[0])


def run_test_vectors(src: Path, workdir: Path, cc: str | None = None) -> tuple[bool, str]:
    """Compile and run the export's ``test_vectors.c``: (passed, its output)."""
    src = Path(src).resolve()
    exe = executable(src, str(src / "test_vectors.c"), workdir / "test_vectors", cc)
    res = subprocess.run([str(exe)], cwd=workdir, capture_output=True, text=True)
    return res.returncode == 0, res.stdout.strip()
