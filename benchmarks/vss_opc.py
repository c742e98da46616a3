"""Object-part compatibility (seed 000 §4, lp.vss.compatibility): the time of one decision.

    .venv/bin/python benchmarks/vss_opc.py              # about 10 s
    .venv/bin/python benchmarks/vss_opc.py --repeats 2000

Two t-stiffener parts (Table 1's model with its two associations, fixtures/vss/models.toml; the true
geometry and the interpretation planes from tests/vss_cases.py),
each the GR result of one camera on noise-free interpretation planes: A from Table 4's camera
(edges 1-5 seen: 2 edges with extents, 4 vertices), B from a camera at the far end (edges 2-7:
7 edges, 8 vertices). Prints, with BLAS/OpenMP threads pinned to 1 (threadpoolctl; the decision
itself is pure Python on 3-tuples, the pinning only keeps numpy's few calls comparable), the median
time (µs) of

- ``compatible(A, B)`` — fits under association 1 (A inserted, one association tried);
- ``compatible(A, B')`` with B' relabelled by the mirror — association 1 fails in step 2, 2 fits;
- ``compatible(A, B + 500 mm)`` — both associations fail in step 2;
- the same with A's data given (``data_a=insert(A)``: a clustering inserts each part once);
- the baseline in the same run: GR (``reconstruct``) of the t-stiffener from one image.

Goal (issue 19): one decision < 1 ms.
"""
from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import timeit
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from vss_cases import C_T_STIFFENER, T_STIFFENER_TRUE, planes_from_truth  # noqa: E402

from lp.vss.compatibility import associations, compatible, insert, relabel  # noqa: E402
from lp.vss.engine import reconstruct  # noqa: E402
from lp.vss.models_toml import read_models_toml  # noqa: E402
from lp.vss.parts import ObjectPart  # noqa: E402

MODEL = read_models_toml(Path(__file__).resolve().parents[1] / "fixtures" / "vss" / "models.toml")["t-stiffener"]
C2 = np.array([5000.0, -2000.0, 4000.0])


def _median_us(fn, repeats):
    """(median, 90th percentile) wall time (µs) of ``repeats`` calls after a warm-up (timeit)."""
    timeit.repeat(fn, number=1, repeat=min(50, repeats))
    ts = timeit.repeat(fn, number=1, repeat=repeats)
    return 1e6 * float(np.median(ts)), 1e6 * float(np.percentile(ts, 90))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1000)
    args = ap.parse_args(argv)
    planes1 = planes_from_truth(MODEL, T_STIFFENER_TRUE, C_T_STIFFENER, (1, 2, 3, 4, 5))
    planes2 = planes_from_truth(MODEL, T_STIFFENER_TRUE, C2, (2, 3, 4, 5, 6, 7))
    a = ObjectPart.from_gr(reconstruct(MODEL, planes1), "t-stiffener")
    b = ObjectPart.from_gr(reconstruct(MODEL, planes2), "t-stiffener")
    bm = relabel(b, associations(MODEL)[1])
    s = np.array([500.0, 0.0, 0.0])
    bs = ObjectPart("t-stiffener", tuple(dataclasses.replace(e, p1=e.p1 + s, p2=e.p2 + s) for e in b.edges),
                    tuple(dataclasses.replace(v, p=v.p + s) for v in b.vertices))
    with threadpool_limits(limits=1):
        data_a, _ = insert(MODEL, a)
        cases = [
            ("GR of the t-stiffener, one image (baseline)", lambda: reconstruct(MODEL, planes1)),
            ("compatible(A, B): fits under association 1", lambda: compatible(MODEL, a, b)),
            ("compatible(A, B mirrored): 1 fails, 2 fits", lambda: compatible(MODEL, a, bm)),
            ("compatible(A, B + 500 mm): both fail", lambda: compatible(MODEL, a, bs)),
            ("  same, A inserted once: A, B", lambda: compatible(MODEL, a, b, data_a=data_a)),
            ("  same, A inserted once: A, B mirrored", lambda: compatible(MODEL, a, bm, data_a=data_a)),
            ("  same, A inserted once: A, B + 500 mm", lambda: compatible(MODEL, a, bs, data_a=data_a)),
        ]
        for name, fn in cases[1:4]:
            assert fn().compatible == ("both fail" not in name), name
        print(f"# OPC decision of two t-stiffener parts (python {platform.python_version()}, "
              f"{platform.machine()}, BLAS/OpenMP threads pinned to 1 by threadpoolctl, {args.repeats} repeats)")
        print(f"{'case':48s} {'median µs':>10s} {'p90 µs':>8s} {'/ GR':>6s}")
        base = None
        for name, fn in cases:
            med, p90 = _median_us(fn, args.repeats)
            base = base or med
            print(f"{name:48s} {med:10.0f} {p90:8.0f} {med / base:6.2f}")
        print("goal: one decision < 1000 µs")


if __name__ == "__main__":
    main()
