"""What the host is: CPU model and instruction-set flags, as /proc/cpuinfo states them (Linux; empty elsewhere)."""

from __future__ import annotations

import platform
from pathlib import Path

SIMD_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16")  # what picks the numeric kernels


def _cpuinfo() -> list[str]:
    try:
        return Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return []


def cpu_model() -> str:
    """The CPU's model name ("AMD EPYC", "Intel(R) Xeon(R) ..."), or platform.processor() without /proc."""
    names = [line.split(":", 1)[1].strip() for line in _cpuinfo() if line.startswith("model name")]
    return names[0] if names else platform.processor()


def cpu_flags() -> set[str]:
    """The first core's instruction-set flags."""
    flags = [line.split(":", 1)[1].split() for line in _cpuinfo() if line.startswith("flags")]
    return set(flags[0]) if flags else set()


def simd_level() -> list[str]:
    """Which of SIMD_FLAGS this CPU has, in SIMD_FLAGS's order."""
    flags = cpu_flags()
    return [f for f in SIMD_FLAGS if f in flags]


def has_native_bf16() -> bool:
    """Whether this CPU multiplies bfloat16 natively (AVX512-BF16 or AMX): elsewhere autocast only emulates it."""
    return bool({"avx512_bf16", "amx_bf16"} & cpu_flags())
