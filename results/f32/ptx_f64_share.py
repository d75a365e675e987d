#!/usr/bin/env python3
"""The share of f64 instructions in the kernels' PTX, per kernel, for the f64 and f32 builds.

Compiles kernels/stages.cu (its headers spliced in, as src/kernel/mod.rs does) with libnvrtc
through ctypes, with the options the CUDA backend uses (--fmad=false, -DRSA_SINGLE for f32), and
counts the instructions of each .entry by type: f64 arithmetic, f32 arithmetic, the rest. Needs
libnvrtc only (no GPU):

    python3 results/f32/ptx_f64_share.py /path/to/libnvrtc.so [compute_61] > results/f32/ptx-f64-share.txt

Static counts: a loop body counts once, however often it runs. The hot kernels' loops are the
overlap and voxel tests, so the static share of the loop-heavy kernels is what to read.
"""
import ctypes
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
HEADERS = ["rsa.h", "philox.h", "geometry.h", "stages.h", "stages.cu"]


def source():
    """stages.cu with each header spliced in once, at its first #include."""
    done = set()
    out = []

    def splice(name):
        if name in done:
            return
        done.add(name)
        for line in open(os.path.join(ROOT, "kernels", name)):
            m = re.match(r'\s*#include "(.+)"', line)
            if m and m.group(1) in HEADERS:
                splice(m.group(1))
            else:
                out.append(line)

    splice("stages.cu")
    return "".join(out)


def compile_ptx(lib, arch, single):
    nvrtc = ctypes.CDLL(lib)
    prog = ctypes.c_void_p()
    src = source().encode()
    check = lambda rc, what: rc == 0 or sys.exit(f"nvrtc {what} failed: {rc}")
    check(nvrtc.nvrtcCreateProgram(ctypes.byref(prog), src, b"stages.cu", 0, None, None), "create")
    opts = [f"--gpu-architecture={arch}".encode(), b"--fmad=false"] + ([b"-DRSA_SINGLE"] if single else [])
    arr = (ctypes.c_char_p * len(opts))(*opts)
    rc = nvrtc.nvrtcCompileProgram(prog, len(opts), arr)
    if rc != 0:
        size = ctypes.c_size_t()
        nvrtc.nvrtcGetProgramLogSize(prog, ctypes.byref(size))
        log = ctypes.create_string_buffer(size.value)
        nvrtc.nvrtcGetProgramLog(prog, log)
        sys.exit(log.value.decode())
    size = ctypes.c_size_t()
    nvrtc.nvrtcGetPTXSize(prog, ctypes.byref(size))
    ptx = ctypes.create_string_buffer(size.value)
    nvrtc.nvrtcGetPTX(prog, ptx)
    return ptx.value.decode()


# instruction families that run on the FP64 (or FP32) units; mov, ld, st and the rest do not
ARITHMETIC = {"add", "sub", "mul", "div", "neg", "abs", "min", "max", "setp", "cvt", "sqrt", "rcp",
              "fma", "selp", "testp", "copysign", "rsqrt", "set"}


def counts(ptx):
    """Per .entry: (f64 arithmetic, f32 arithmetic, other instructions)."""
    kernels = {}
    name = None
    for line in ptx.splitlines():
        m = re.match(r"\s*\.visible \.entry (\w+)\(", line)
        if m:
            name = m.group(1)
            kernels[name] = [0, 0, 0]
            continue
        s = line.strip()
        if name is None or not s or s.startswith(("//", ".", "{", "}", "$", ")")) or s.endswith(":"):
            continue
        op = s.split()[0].rstrip(";")
        if op.startswith("@"):
            op = s.split()[1]
        family = op.split(".")[0]
        if family in ARITHMETIC and ".f64" in op:
            kernels[name][0] += 1
        elif family in ARITHMETIC and ".f32" in op:
            kernels[name][1] += 1
        else:
            kernels[name][2] += 1
    return kernels


def main():
    lib = sys.argv[1]
    arch = sys.argv[2] if len(sys.argv) > 2 else "compute_61"
    print(f"PTX instruction mix per kernel ({arch}, --fmad=false), static counts")
    for single in (False, True):
        build = "f32" if single else "f64"
        print(f"\n{build} build: kernel, f64 arithmetic, f32 arithmetic, other (integer, moves, memory, control), f64 share")
        total = [0, 0, 0]
        for kernel, (d, f, o) in counts(compile_ptx(lib, arch, single)).items():
            n = d + f + o
            total = [a + b for a, b in zip(total, (d, f, o))]
            print(f"  {kernel:32s} {d:6d} {f:6d} {o:6d}  {d / max(n, 1):6.1%}")
        n = sum(total)
        print(f"  {'all':32s} {total[0]:6d} {total[1]:6d} {total[2]:6d}  {total[0] / max(n, 1):6.1%}")


if __name__ == "__main__":
    main()
