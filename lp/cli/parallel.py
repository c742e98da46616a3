"""The options every command that runs many jobs shares (``--workers``, ``--scheduler``,
``--job-timeout``), and their reading into :func:`lp.jobs.run_jobs`'s keywords. Not a command."""
from __future__ import annotations

__all__ = ["add_parallel_arguments", "parallel_options"]


def add_parallel_arguments(p, default_workers: str = "the number of cores") -> None:
    """Add ``--workers N``, ``--scheduler ADDRESS`` and ``--job-timeout S`` to the parser ``p``."""
    g = p.add_argument_group("running many jobs (docs/scale.md)")
    g.add_argument("--workers", type=int, metavar="N",
                   help=f"worker processes of a local Dask cluster (default: {default_workers}); 1 runs "
                        "in this process without Dask")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask cluster's scheduler, tcp://HOST:PORT (default: "
                        "$DASK_SCHEDULER_ADDRESS if set; --workers is then ignored)")
    g.add_argument("--job-timeout", type=float, metavar="S",
                   help="record a job that runs longer than S seconds as timed out and go on")


def parallel_options(args) -> dict:
    """``{"workers", "scheduler", "job_timeout"}`` from the parsed ``args`` (values checked by
    :func:`lp.jobs.run_jobs`)."""
    return {"workers": getattr(args, "workers", None), "scheduler": getattr(args, "scheduler", None),
            "job_timeout": getattr(args, "job_timeout", None)}
