"""Job functions for tests/test_jobs.py, in a module of their own so that Dask workers (local
processes and the separately started ``dask worker``) import them by name."""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np

from lp.jobs import job_rng, once


def noisy_solve(index, root):
    """A small least-squares solve on noise drawn from the job's own generator (bit-exact values)."""
    rng = job_rng(root, index)
    A = rng.normal(size=(40, 6))
    b = rng.normal(size=40)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    return x.tobytes()


def fail_some(index, bad):
    """Raises for the indices in ``bad``."""
    if index in bad:
        raise ValueError(f"job {index} is bad\non purpose")
    return index * 10


def sleep_for(index, seconds):
    """Sleeps ``seconds[index]`` and returns the index."""
    time.sleep(seconds[index])
    return index


def die_once(index, marker_dir):
    """Job 3 kills its own worker process the first time it runs (a marker file remembers it); every
    job sleeps a little so that the others are spread over the workers."""
    time.sleep(0.1)
    if index == 3:
        marker = Path(marker_dir) / "died"
        if not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
    return index, os.getpid()


def count_setups(index, marker_dir):
    """Uses :func:`lp.jobs.once` for its set-up; the set-up appends a line to a file per call."""
    def setup():
        with open(Path(marker_dir) / f"setup-{os.getpid()}", "a") as fh:
            fh.write("x\n")
        return 7

    return once(("count_setups", str(marker_dir)), setup) + index
