"""The core's multiply-add rate for 256-bit and 512-bit float32 vectors, measured directly.

A loop of independent fused multiply-adds on registers only (no memory access), written in
LLVM IR and compiled for this CPU with llvmlite (which Numba already needs), is the ceiling that
any float32 kernel can reach at a given vector width. ``bench_pcn.py`` prints the fused
kernels' rate against it, so a reader sees whether a kernel is bound by arithmetic at the width
LLVM compiles it to, or by something else.

Usage: ``python benchmarks/fma_peak.py`` (prints GFLOP/s per core and for all cores, for 8-
and 16-float vectors), or ``from fma_peak import fma_peak``.
"""

from __future__ import annotations

import ctypes
import os
import threading
import time

#: independent accumulators: enough to cover the FMA latency (4 cycles) on 2 ports twice over
ACCUMULATORS = 12


def _ir(lanes: int, accs: int) -> str:
    vt = f"<{lanes} x float>"
    init = f"<{', '.join(['float 1.0'] * lanes)}>"
    mul = f"<{', '.join(['float 0x3FEFFFFFE0000000'] * lanes)}>"  # 0.99999994
    add = f"<{', '.join(['float 0x3E80000000000000'] * lanes)}>"  # 2**-23
    lines = [f"declare {vt} @llvm.fma.v{lanes}f32({vt}, {vt}, {vt})",
             "define void @fma_loop(i64 %n, float* %out) {",
             "entry:", "  br label %loop", "loop:",
             "  %i = phi i64 [0, %entry], [%i.next, %loop]"]
    for k in range(accs):
        lines.append(f"  %a{k} = phi {vt} [{init}, %entry], [%b{k}, %loop]")
    for k in range(accs):
        lines.append(f"  %b{k} = call {vt} @llvm.fma.v{lanes}f32({vt} %a{k}, {vt} {mul}, "
                     f"{vt} {add})")
    lines += ["  %i.next = add i64 %i, 1", "  %done = icmp eq i64 %i.next, %n",
              "  br i1 %done, label %exit, label %loop", "exit:"]
    prev = "%b0"
    for k in range(1, accs):  # keep every accumulator alive
        lines.append(f"  %s{k} = fadd {vt} {prev}, %b{k}")
        prev = f"%s{k}"
    lines += [f"  %p = bitcast float* %out to {vt}*", f"  store {vt} {prev}, {vt}* %p, align 4",
              "  ret void", "}"]
    return "\n".join(lines)


_ENGINES = {}


def _compiled(lanes: int):
    import llvmlite.binding as llvm

    if lanes not in _ENGINES:
        try:
            llvm.initialize_native_target()
            llvm.initialize_native_asmprinter()
        except RuntimeError:  # newer llvmlite initialises itself
            pass
        target = llvm.Target.from_default_triple()
        features = llvm.get_host_cpu_features().flatten()
        if lanes == 16:  # without this LLVM splits 512-bit vectors on cores it tunes for 256
            features += ",-prefer-256-bit"
        tm = target.create_target_machine(cpu=llvm.get_host_cpu_name(), features=features,
                                          opt=2)
        mod = llvm.parse_assembly(_ir(lanes, ACCUMULATORS))
        mod.verify()
        engine = llvm.create_mcjit_compiler(mod, tm)
        engine.finalize_object()
        fn = ctypes.CFUNCTYPE(None, ctypes.c_int64, ctypes.c_void_p)(
            engine.get_function_address("fma_loop"))
        _ENGINES[lanes] = (engine, mod, fn)
    return _ENGINES[lanes][2]


def fma_peak(lanes: int = 8, threads: int = 1, seconds: float = 0.2, rounds: int = 5) -> float:
    """Best float32 GFLOP/s of ``threads`` threads each running the register-only FMA loop.

    ``lanes`` 8 = 256-bit vectors (``ymm``), 16 = 512-bit (``zmm``; needs AVX-512). ctypes
    releases the GIL during the call, so the threads run on separate cores.
    """
    fn = _compiled(lanes)
    out = (ctypes.c_float * 16 * max(1, threads))()
    per_iter = ACCUMULATORS * lanes * 2
    n = 1 << 16
    while True:  # calibrate: one call of about ``seconds``
        t0 = time.perf_counter()
        fn(n, ctypes.addressof(out))
        dt = time.perf_counter() - t0
        if dt > seconds / 4:
            n = max(n, int(n * seconds / dt))
            break
        n *= 4
    best = 0.0
    for _ in range(rounds):
        ths = [threading.Thread(target=fn, args=(n, ctypes.addressof(out) + 64 * i))
               for i in range(threads)]
        t0 = time.perf_counter()
        for t in ths:
            t.start()
        for t in ths:
            t.join()
        best = max(best, threads * n * per_iter / (time.perf_counter() - t0) / 1e9)
    return best


def main():
    cores = os.cpu_count()
    for lanes, name in ((8, "256-bit (ymm)"), (16, "512-bit (zmm)")):
        try:
            one = fma_peak(lanes, 1)
            allc = fma_peak(lanes, cores)
        except (RuntimeError, OSError, ValueError) as exc:  # LLVM cannot target this CPU
            print(f"{name}: not measured ({type(exc).__name__}: {exc})")
            continue
        print(f"float32 FMA peak, {name}: {one:.1f} GFLOP/s on one core, {allc:.1f} on "
              f"{cores} cores")


if __name__ == "__main__":
    main()
