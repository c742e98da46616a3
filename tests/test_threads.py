"""lp.threads.blas_threads: the limit holds inside the block and the caller's setting comes back."""
import numpy  # noqa: F401  (loads the BLAS that the test limits)
from threadpoolctl import threadpool_info

from lp.threads import blas_threads


def _blas_threads():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_limit_inside_and_restored_after():
    before = _blas_threads()
    assert before, "numpy's BLAS not seen by threadpoolctl"
    with blas_threads(1):
        assert all(n == 1 for n in _blas_threads())
        with blas_threads(None):
            assert all(n == 1 for n in _blas_threads())
    assert _blas_threads() == before
