"""Counting and enumerating the partitions of a set (seed 000, Appendix C).

- :func:`stirling2` ``S(n, r)``: the number of ways to split n distinct elements into r non-empty,
  unordered cells, by Appendix C's explicit formula
  ``S(n, r) = (1/r!) Σ_{i=0..r} (−1)^i C(r, i) (r − i)^n``, in exact integer arithmetic;
- :func:`bell` ``P(n) = Σ_{r=0..n} S(n, r)``: the number of partitions of an n-set (Appendix C sums
  from r = 1, which is the same for n ≥ 1; the r = 0 term makes ``P(0) = 1``, the empty partition);
- :func:`set_partitions`: every partition of ``{0, …, n−1}`` once, as restricted-growth strings
  (``a[0] = 0``, ``a[i] ≤ 1 + max(a[:i])``: element i goes to cell ``a[i]``), in lexicographic
  order of the strings.
"""
from __future__ import annotations

from math import comb, factorial

from lp.errors import InputError

__all__ = ["stirling2", "bell", "set_partitions", "rgs_to_partition"]


def _check_count(name, value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InputError(None, name, f"must be an integer ≥ 0, got {value!r}")


def stirling2(n: int, r: int) -> int:
    """Stirling number of the second kind ``S(n, r)`` (Appendix C's formula, exact integers).

    Takes integers ``n, r ≥ 0``; returns ``S(n, r)`` (0 when ``r > n`` or ``r = 0 < n``;
    ``S(0, 0) = 1``). Raises :class:`InputError` for a negative or non-integer argument.
    """
    _check_count("n", n)
    _check_count("r", r)
    total = sum((-1) ** i * comb(r, i) * (r - i) ** n for i in range(r + 1))
    return total // factorial(r)


def bell(n: int) -> int:
    """Bell number ``P(n) = Σ_r S(n, r)``: the number of partitions of a set of n elements.

    Takes an integer ``n ≥ 0``; returns the exact integer (1, 1, 2, 5, 15, 52, 203, …).
    Raises :class:`InputError` for a negative or non-integer n.
    """
    _check_count("n", n)
    return sum(stirling2(n, r) for r in range(n + 1))


def set_partitions(n: int):
    """Yield every partition of ``{0, …, n−1}`` once, as a restricted-growth string.

    Takes an integer ``n ≥ 0``; yields ``bell(n)`` tuples ``a`` of length n (``a[i]`` is the cell of
    element i, cells numbered by first appearance), in lexicographic order; for ``n = 0`` the one
    empty tuple. The tuple yielded is a fresh copy. Raises :class:`InputError` for a bad n.
    """
    _check_count("n", n)
    if n == 0:
        yield ()
        return
    a = [0] * n
    m = [0] * n          # m[i] = max(a[:i+1])
    while True:
        yield tuple(a)
        # the rightmost position that can still grow (a[i] ≤ m[i−1]); i = 0 never can
        i = n - 1
        while i > 0 and a[i] > m[i - 1]:
            i -= 1
        if i == 0:
            return
        a[i] += 1
        m[i] = max(m[i - 1], a[i])
        for j in range(i + 1, n):
            a[j] = 0
            m[j] = m[i]


def rgs_to_partition(rgs) -> tuple[tuple[int, ...], ...]:
    """The partition of ``{0, …, n−1}`` that a restricted-growth string describes.

    Takes a sequence of cell numbers; returns a tuple of clusters, each a sorted tuple of element
    indices, the clusters in the order of their smallest element (the canonical form used in
    :mod:`lp.vss.clustering`).
    """
    cells: dict[int, list[int]] = {}
    for i, c in enumerate(rgs):
        cells.setdefault(c, []).append(i)
    return tuple(tuple(v) for v in sorted(cells.values(), key=lambda v: v[0]))
