"""The machine and software a result was computed with (the ``environment`` record of the JSON
outputs, docs/report-json.md#environment).

Two reports of the same input can differ in their last digits because of the CPU, the BLAS library
and its threads, or the versions of numpy, scipy, casadi or OpenCascade. :func:`environment` records
them so that a reader can tell why. Package versions are read from the installed distributions'
metadata (``importlib.metadata``): no heavy package is imported just to read its version.
"""
from __future__ import annotations

import copy
import functools
import os
import platform
from importlib import metadata

__all__ = ["environment", "PACKAGES", "BLAS_VARIABLES"]

#: key in ``environment()["packages"]`` -> distribution names tried in order (first installed wins)
PACKAGES = {
    "lp": ("lp-photogrammetry",),  # the distribution's name (the import name is lp)
    "numpy": ("numpy",),
    "scipy": ("scipy",),
    "casadi": ("casadi",),
    "cadquery": ("cadquery",),
    "OCP": ("cadquery-ocp", "cadquery_ocp"),
    "opencv": ("opencv-contrib-python-headless", "opencv-contrib-python", "opencv-python-headless", "opencv-python"),
    "matplotlib": ("matplotlib",),
    "threadpoolctl": ("threadpoolctl",),
    "tqdm": ("tqdm",),
    "dask": ("dask",),
    "distributed": ("distributed",),
}


def _version(names) -> str | None:
    for n in names:
        try:
            return metadata.version(n)
        except metadata.PackageNotFoundError:
            continue
    return None


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "Model", "Processor") and value.strip():
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or None


def _cores() -> dict:
    usable = None
    if hasattr(os, "sched_getaffinity"):
        try:
            usable = len(os.sched_getaffinity(0))
        except OSError:
            usable = None
    return {"logical": os.cpu_count(), "usable": usable}


def _blas() -> list:
    """threadpoolctl's view of the BLAS/LAPACK and OpenMP libraries loaded (numpy's at least)."""
    try:
        import numpy  # noqa: F401  (loads numpy's BLAS so that threadpoolctl sees it; lp imports it anyway)
        from threadpoolctl import threadpool_info
    except ImportError:
        return []
    keys = ("user_api", "internal_api", "prefix", "version", "num_threads", "threading_layer", "architecture")
    rows = [{k: info.get(k) for k in keys} for info in threadpool_info()]
    # in a fixed order: threadpoolctl lists the libraries in the order they were loaded, which differs
    # between runs of the same command
    return sorted(rows, key=lambda r: tuple(str(r[k]) for k in ("user_api", "internal_api", "prefix", "version")))


#: environment variables that change which BLAS kernel runs or how many threads it uses (and so the
#: last digits of a result): OPENBLAS_CORETYPE picks OpenBLAS's kernel regardless of the CPU
BLAS_VARIABLES = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@functools.lru_cache(maxsize=1)
def _environment() -> dict:
    return {
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "cores": _cores(),
        "blas": _blas(),
        "blas_variables": {k: os.environ[k] for k in BLAS_VARIABLES if k in os.environ},
        "packages": {k: _version(v) for k, v in PACKAGES.items()},
    }


def environment() -> dict:
    """The record of the machine and the software, a JSON-serialisable dict (a fresh copy each call):

    ``python`` (version), ``python_implementation``, ``platform``
    (``platform.platform()``), ``machine`` (e.g. ``x86_64``), ``cpu`` (the model name of
    /proc/cpuinfo, else ``platform.processor()``, else ``None``), ``cores`` (``{"logical": os.cpu_count(),
    "usable": cores this process may run on}``), ``blas`` (one object per BLAS/OpenMP library loaded, from
    threadpoolctl: ``user_api``, ``internal_api`` (e.g. ``"openblas"``), ``prefix``, ``version``,
    ``num_threads``, ``threading_layer``, ``architecture``; empty when threadpoolctl is missing; sorted by
    library), ``blas_variables`` (those of :data:`BLAS_VARIABLES` that are set, name -> value) and
    ``packages`` (version string or ``None`` when not installed, for every key of :data:`PACKAGES`).
    Computed once per process (the thread counts are those of the first call).
    """
    return copy.deepcopy(_environment())
