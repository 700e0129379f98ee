"""Where a file was made: Python, numpy, the BLAS kernel and the CPU (informational).

Recorded in every certificate's ``provenance.machine`` and in the F-16 data files'
fit records. Never part of a hash: a problem's exact content must not depend on the
machine, and this record is how a user can see that it does not.
"""

from __future__ import annotations

import functools
import platform
from pathlib import Path


def _openblas_core() -> str | None:
    """The OpenBLAS kernel numpy's BLAS runs (e.g. 'Haswell', 'Sandybridge'), if it says."""
    import ctypes
    import glob
    import os

    import numpy as np

    here = os.path.dirname(np.__file__)
    for lib in sorted(glob.glob(os.path.join(here, os.pardir, "numpy.libs", "*openblas*"))):
        try:
            dll = ctypes.CDLL(lib)
        except OSError:
            continue
        for fn in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename",
                   "openblas_get_corename64_", "openblas_get_corename"):
            f = getattr(dll, fn, None)
            if f is not None:
                f.restype = ctypes.c_char_p
                try:
                    return f().decode("ascii", "replace")
                except Exception:  # noqa: BLE001 - informational only
                    return None
    return None


@functools.lru_cache(maxsize=1)
def machine() -> dict[str, str]:
    """``{"python", "numpy", "blas", "cpu"}`` as strings; never raises."""
    out = {"python": platform.python_version()}
    try:
        import numpy as np

        out["numpy"] = np.__version__
        blas = "unknown"
        try:
            cfg = np.show_config(mode="dicts")
            b = cfg.get("Build Dependencies", {}).get("blas", {})
            blas = f"{b.get('name', '?')} {b.get('version', '')}".strip()
        except Exception:  # noqa: BLE001 - older numpy has no dict mode
            pass
        core = _openblas_core()
        out["blas"] = blas + (f" (core {core})" if core else "")
    except Exception:  # noqa: BLE001
        out["numpy"] = out["blas"] = "unknown"
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    out["cpu"] = cpu or "unknown"
    return out


__all__ = ["machine"]
