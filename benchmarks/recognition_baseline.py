"""The stage timer of a checkout of lp (both sides of ``benchmarks/recognition.py --baseline``).

Run as a child process with ``PYTHONPATH`` set to that checkout, so that ``import lp`` is its code:
it builds the eight models of :data:`lp.recognition.scenes.MODEL_NAMES`, then reads pickled jobs
``(left image, right image, left camera, right camera)`` from stdin, one after another, and answers
each with the pickled seconds ``(stereo, features, matching)`` of ``stereo_boundaries →
extract_features → recognize`` on one core (BLAS and OpenCV pinned to 1 thread); ``None`` ends it.
Nothing else goes to stdout (other output is sent to stderr).
"""
from __future__ import annotations

import os
import pickle
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> int:
    out = sys.stdout.buffer
    sys.stdout = sys.stderr
    import cv2
    from threadpoolctl import threadpool_limits

    from lp.recognition import features, matching, models, stereo
    from lp.recognition import scenes as S

    cv2.setNumThreads(1)
    with threadpool_limits(limits=1):
        mods = [models.model_from_step(S.model_path(m), name=m) if m == "freeform"
                else models.model_from_part(S.model_path(m), name=m) for m in S.MODEL_NAMES]
        print(f"baseline lp: {stereo.__file__}", file=sys.stderr)
        while True:
            job = pickle.load(sys.stdin.buffer)
            if job is None:
                return 0
            left, right, lc, rc = job
            t0 = time.perf_counter()
            b = stereo.stereo_boundaries(left, right, lc, rc)
            t1 = time.perf_counter()
            f = features.extract_features(b)
            t2 = time.perf_counter()
            matching.recognize(mods, b, f)
            pickle.dump((t1 - t0, t2 - t1, time.perf_counter() - t2), out)
            out.flush()


if __name__ == "__main__":
    raise SystemExit(main())
