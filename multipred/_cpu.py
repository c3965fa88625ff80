"""What the CPU that Numba compiles for offers the kernels: the number of vector registers.

The register tiles of MultiPredNet's fused kernels (``multipred.pcn._fused_kernels``) hold up to
31 vectors at once. CPUs with AVX-512 have 32 vector registers (also for 256-bit code, through AVX-512VL); AVX2
CPUs without it (AMD Zen 1-3, many small and older Intel parts) have 16, and the large tile
spills to the stack there. Numba compiles for the host unless ``NUMBA_CPU_NAME`` /
``NUMBA_CPU_FEATURES`` say otherwise, so this module reads the same setting.
"""

from __future__ import annotations


def _target_features() -> set[str]:
    """Enabled feature names (``avx2``, ``avx512f``, ...) of Numba's compilation target."""
    from numba.core import config

    if config.CPU_FEATURES is not None:  # an explicit target, e.g. for a portable cache
        return {f[1:] for f in str(config.CPU_FEATURES).split(",") if f.startswith("+")}
    if config.CPU_NAME not in (None, "host"):
        return set()  # a named CPU without features: assume the smallest register file
    import llvmlite.binding as llvm

    return {name for name, on in llvm.get_host_cpu_features().items() if on}


def vector_registers(features: set[str] | None = None) -> int:
    """32 where AVX-512 is available, else 16 (the x86-64 AVX/SSE register file)."""
    features = _target_features() if features is None else features
    return 32 if "avx512f" in features else 16


#: vector registers of Numba's compilation target on this machine
VECTOR_REGISTERS = vector_registers()
