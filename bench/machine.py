"""The machine a benchmark ran on, as its results record it."""
from __future__ import annotations

import platform
from pathlib import Path


def machine() -> str:
    """The processor's model name and widest vector extension (from /proc/cpuinfo, e.g. "AMD
    EPYC, AVX2"), or the architecture where that cannot be read."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine()
    name = next((ln.split(":", 1)[1].strip() for ln in info.splitlines() if ln.startswith("model name")), "")
    flags = next((ln.split(":", 1)[1].split() for ln in info.splitlines() if ln.startswith("flags")), [])
    isa = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    return f"{name or platform.machine()}, {isa}"
