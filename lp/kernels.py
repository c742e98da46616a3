"""Symbolic residual kernels: casadi builds the exact Jacobians, gcc compiles them.

For an observation type the kernel of one row takes

    (global ambient values..., latent, data, sqrt_info (4, row-major 2x2), pad)

and whitens the residual ``r = L · (q_pred − q_obs)``. The Jacobians are taken with respect to the
*tangent* increments of the globals and of the latent, at zero increment (lp.variables).

Two kernels per observation type, each a function of one row (:class:`RowFunction`):

- **fused** (latent dim 0 or 1): sums, inside compiled code, each row's contribution to the
  reduced (Schur-complemented) normal matrix and gradient, and returns per row only what the
  back-substitution of its latent needs. Rows never leave C as Jacobians.
- **blocks**: returns each row's whitened residual and Jacobian blocks, for tie points (whose
  latent spans several rows) and for the final statistics (redundancy numbers).

A compiled kernel is casadi's generated C for one row plus a loop over a run-time number of rows
(its ``_rows`` entry point, called through ctypes on numpy memory): a batch evaluates exactly its
rows, whatever their number, and one compiled file serves every batch of the same symbolic form.
A weight-0 row has ``pad = 1`` and zero ``sqrt_info``; it contributes nothing.

Compilation runs in the background: the kernels asked for are collected until one is first evaluated,
then compiled together, one gcc run (one translation unit) per CPU, fused and point kernels before
the blocks kernels, at -O1, or -O3 for the kernels of a batch of :data:`HOT_ROWS` rows or more
(``LP_CFLAGS`` overrides). Compiled kernels are cached on disk by the hash of their casadi
serialisation and flags (``LP_CACHE_DIR``, default ``~/.cache/lp``); a library is written under a
name of its own and linked and renamed onto each kernel's entry, so processes compiling the same
kernel at once never load a partial file. Set ``LP_COMPILE=0``, or lack a C compiler, to run casadi's
interpreter instead (same numbers, a few times slower).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = [
    "RowKernels", "RowFunction", "Bound", "kernels_for", "run_buffers", "PointsKernel", "BatchRunner",
    "prior_function", "present_function", "maybe_compile", "cache_dir", "compile_enabled", "cflags",
    "n_threads", "BLOCK_ROWS", "HOT_ROWS", "THREAD_MIN_ROWS", "compile_stats", "flush",
]

#: rows per evaluation call; the fused kernel's sums are formed per block of this many rows and the
#: blocks' sums added in order, so the result does not depend on how many threads ran the blocks
BLOCK_ROWS = 4096
#: fewest rows of one linearisation for which the blocks are spread over threads (below, the threads'
#: start-up costs more than they save; benchmarks/cylinder_rims.py measures it)
THREAD_MIN_ROWS = 16384

_LOCK = threading.Lock()
_MEMO: dict = {}
_POOL = None  # evaluation threads
_CC_POOL = None  # gcc processes
#: compiles started by this process, and their total gcc seconds (benchmarks/first_run.py prints them)
_STATS = {"compiles": 0, "kernels": 0, "seconds": 0.0}


def compile_stats() -> dict:
    """``{"compiles": n, "kernels": k, "seconds": s}``: the gcc runs this process started, the kernels they
    compiled and their summed wall time."""
    return dict(_STATS)


def cache_dir() -> Path:
    """Where compiled kernels are kept."""
    return Path(os.environ.get("LP_CACHE_DIR", Path.home() / ".cache" / "lp"))


def compile_enabled() -> bool:
    """True when kernels are compiled to C (LP_COMPILE != 0 and a C compiler is found)."""
    return os.environ.get("LP_COMPILE", "1") != "0" and shutil.which(os.environ.get("CC", "gcc")) is not None


#: a batch of at least this many rows gets its kernels compiled at -O3 (unless LP_CFLAGS says otherwise):
#: there the kernels' speed pays for the longer compile
HOT_ROWS = 10_000


def cflags(hot: bool = False) -> list:
    """Optimisation flags for the kernels: LP_CFLAGS when set, else ``-O1``, or ``-O3`` for ``hot``
    kernels (those of a batch of at least :data:`HOT_ROWS` rows). docs/solver.md compares the levels:
    -O2/-O3 compile in about twice the time of -O1 for kernels 4-12 % faster."""
    env = os.environ.get("LP_CFLAGS")
    if env is not None:
        return env.split()
    return ["-O3"] if hot else ["-O1"]


def _cc_pool() -> ThreadPoolExecutor:
    global _CC_POOL
    with _LOCK:
        if _CC_POOL is None:
            _CC_POOL = ThreadPoolExecutor(max(1, os.cpu_count() or 1), thread_name_prefix="lp-gcc")
    return _CC_POOL


def _generate(f: ca.Function, extra: str = "") -> str:
    """casadi's C for ``f`` (in memory: no files), then ``extra``."""
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    return cg.dump() + extra


def _build(jobs: list, flags: list) -> None:
    """Compile the kernels ``jobs`` (``(src, out, name, future)``) with ``flags`` into one shared library, in one gcc
    run (gcc's own start-up, about 40 ms, is paid once), and install it under each kernel's cache name:
    hard links to a file of this process's own, each renamed onto its entry in one step, so processes
    that compile the same kernel at once (pytest-xdist workers on an empty cache) each install a whole
    file, and none reads a half-written one. Sets each job's future (the path, or the exception)."""
    import re
    import time

    t0 = time.perf_counter()
    try:
        out_dir = jobs[0][1].parent
        out_dir.mkdir(parents=True, exist_ok=True)
        parts = []
        for src, _, _, _ in jobs:
            # one translation unit: every kernel's macros (its prefixed names) are undone after it
            names = dict.fromkeys(re.findall(r"^\s*#define\s+([A-Za-z_]\w*)", src, flags=re.M))
            parts.append(src + "\n" + "".join(f"#undef {m}\n" for m in names))
        with tempfile.TemporaryDirectory() as tmp:
            c_file = Path(tmp, "k.c")
            c_file.write_text("\n".join(parts))
            fd, so_tmp = tempfile.mkstemp(prefix=f".{jobs[0][1].stem}.", suffix=".so.tmp", dir=out_dir)
            os.close(fd)
            try:
                cmd = [os.environ.get("CC", "gcc"), *flags, "-fPIC", "-shared", "-o", so_tmp, str(c_file), "-lm"]
                res = subprocess.run(cmd, capture_output=True, text=True)
                if res.returncode != 0:
                    raise RuntimeError(f"compiling kernel {jobs[0][2]} failed: {res.stderr[:500]}")
                for _, out, _, _ in jobs:
                    fd, link_tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".so.tmp", dir=out_dir)
                    os.close(fd)
                    os.unlink(link_tmp)
                    try:
                        os.link(so_tmp, link_tmp)
                    except OSError:  # no hard links here: a copy
                        shutil.copyfile(so_tmp, link_tmp)
                    os.replace(link_tmp, out)
            finally:
                if os.path.exists(so_tmp):
                    os.unlink(so_tmp)
    except Exception as exc:
        for *_, fut in jobs:
            fut.set_exception(exc)
        return
    with _LOCK:
        _STATS["compiles"] += 1
        _STATS["kernels"] += len(jobs)
        _STATS["seconds"] += time.perf_counter() - t0
    for _, out, _, fut in jobs:
        fut.set_result(out)


_PENDING: list = []  # (priority, flags, src, out, name, future) not yet given to the compiler


class _Pending(Future):
    """A compile not started yet: asking for its result starts every pending compile (:func:`flush`)."""

    def result(self, timeout=None):
        if not self.done():
            flush()
        return super().result(timeout)


def flush() -> None:
    """Start compiling every pending kernel: the kernels of each priority (lower first) in one group per
    CPU, balanced by the size of their C source, on the pool of gcc processes."""
    with _LOCK:
        jobs = list(_PENDING)
        _PENDING.clear()
    if not jobs:
        return
    n = max(1, os.cpu_count() or 1)
    pool = _cc_pool()
    for prio, flags in sorted({(j[0], tuple(j[1])) for j in jobs}):
        these = sorted((j for j in jobs if j[0] == prio and tuple(j[1]) == flags), key=lambda j: -len(j[2]))
        groups = [[] for _ in range(min(n, len(these)))]
        sizes = [0] * len(groups)
        for j in these:  # largest first onto the lightest group
            k = sizes.index(min(sizes))
            groups[k].append(j[2:])
            sizes[k] += len(j[2])
        for g in groups:
            for *_, fut in g:
                fut.set_running_or_notify_cancel()
            pool.submit(_build, g, list(flags))


def _submit(f: ca.Function, extra: str = "", priority: int = 0, hot: bool = False) -> Future:
    """Ask for ``f`` compiled (its C source plus ``extra``): a Future of the shared library's path, done
    at once when the cache holds it; otherwise the compile waits, with the others asked for, until some
    result is needed (:func:`flush`). The cache name hashes casadi's serialisation of ``f`` (a complete
    description, 3× cheaper than generating its C), ``extra``, casadi's version and the flags; the C is
    generated only to compile. Raises whatever serialisation or code generation raises."""
    flags = cflags(hot)
    key = f.serialize() + "\0" + extra + "\0" + ca.__version__ + "\0" + " ".join(flags)
    digest = hashlib.sha1(key.encode()).hexdigest()[:16]
    out = cache_dir() / f"{f.name()}_{digest}.so"
    if out.exists():
        fut = Future()
        fut.set_result(out)
        return fut
    src = _generate(f, extra)
    with _LOCK:
        for job in _PENDING:
            if job[3] == out:
                return job[5]
        fut = _Pending()
        _PENDING.append((priority, flags, src, out, f.name(), fut))
    return fut


def maybe_compile(f: ca.Function) -> ca.Function:
    """Compiled version of ``f`` (casadi.external) when compilation is enabled and works, else ``f``."""
    if not compile_enabled():
        return f
    try:
        return ca.external(f.name(), str(_submit(f).result()))
    except Exception as exc:  # no compiler, read-only cache...
        warnings.warn(f"lp: running kernel {f.name()} interpreted ({exc})", RuntimeWarning, stacklevel=2)
        return f


def _driver(f: ca.Function, shared, reduce) -> str:
    """C of ``<name>_rows(n, in, out)``: the row function of ``f`` over n rows; inputs in ``shared``
    are one vector for all rows, the others and the outputs not in ``reduce`` advance by their size per
    row; outputs in ``reduce`` are added up over the rows (onto what the caller put there)."""
    name = f.name()
    n_in, n_out = f.n_in(), f.n_out()
    lines = [
        "", "/* lp: the row function over a run-time number of rows */",
        f"CASADI_SYMBOL_EXPORT int {name}_rows(long long n, const casadi_real** in, casadi_real** out) {{",
        f"  const casadi_real* arg[{max(f.sz_arg(), n_in, 1)}];",
        f"  casadi_real* res[{max(f.sz_res(), n_out, 1)}];",
        f"  casadi_int iw[{max(f.sz_iw(), 1)}];",
        f"  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * {max(f.sz_w(), 1)});",
        "  long long i, k;",
        "  if (!w) return 1;",
    ]
    for j in reduce:
        lines.append(f"  casadi_real t{j}[{max(f.numel_out(j), 1)}];")
    for j in range(n_in):
        if j in shared:
            lines.append(f"  arg[{j}] = in[{j}];")
    for j in reduce:
        lines.append(f"  res[{j}] = t{j};")
    lines.append("  for (i = 0; i < n; ++i) {")
    for j in range(n_in):
        if j not in shared:
            lines.append(f"    arg[{j}] = in[{j}] + i * {f.numel_in(j)};")
    for j in range(n_out):
        if j not in reduce:
            lines.append(f"    res[{j}] = out[{j}] + i * {f.numel_out(j)};")
    lines.append("    if (casadi_f0(arg, res, iw, w, 0)) { free(w); return 1; }")
    for j in reduce:
        lines.append(f"    for (k = 0; k < {f.numel_out(j)}; ++k) out[{j}][k] += t{j}[k];")
    lines += ["  }", "  free(w);", "  return 0;", "}", ""]
    return "#include <stdlib.h>\n" + "\n".join(lines)


class RowFunction:
    """A casadi Function of one row evaluated over any number of rows of numpy memory.

    ``shared``: indices of the inputs common to every row (one vector each); the other inputs are
    (n, size) arrays. ``reduce``: indices of the outputs summed over the rows (one vector each, added
    onto); the other outputs are (n, size) arrays. Every input and output is dense, casadi's
    column-major order within a row. Compiled (in the background; ``priority`` orders the compiles,
    ``hot`` asks for :func:`cflags` of a hot kernel) when compilation is enabled, else run by casadi's
    interpreter.
    """

    def __init__(self, f: ca.Function, shared=(), reduce=(), priority: int = 0, hot: bool = False):
        self.f = f
        self.shared = frozenset(shared)
        self.reduce = frozenset(reduce)
        self.in_sizes = [f.numel_in(i) for i in range(f.n_in())]
        self.out_sizes = [f.numel_out(i) for i in range(f.n_out())]
        self._fn = None
        self._maps = {}
        self._lock = threading.Lock()
        self._future = None
        if compile_enabled():
            try:
                self._future = _submit(f, _driver(f, self.shared, self.reduce), priority, hot)
            except Exception as exc:  # pragma: no cover - code generation failed
                self._warn(exc)

    def _warn(self, exc):
        warnings.warn(f"lp: running kernel {self.f.name()} interpreted ({exc})", RuntimeWarning, stacklevel=3)

    def _compiled(self):
        """The ctypes entry point, None when interpreted (waits for the compiler the first time)."""
        if self._future is None:
            return None
        if self._fn is None:
            with self._lock:
                if self._fn is None and self._future is not None:
                    try:
                        lib = ctypes.CDLL(str(self._future.result()))
                        fn = getattr(lib, f"{self.f.name()}_rows")
                        fn.argtypes = [ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p]
                        fn.restype = ctypes.c_int
                        self._lib, self._fn = lib, fn
                    except Exception as exc:  # no compiler, read-only cache...
                        self._warn(exc)
                        self._future = None
        return self._fn

    @property
    def compiled(self) -> bool:
        """True when the rows run compiled code (waits for the compiler)."""
        return self._compiled() is not None

    def bind(self, n: int, ins: list, outs: list) -> "Bound":
        """A :class:`Bound` evaluation of ``n`` rows on these arrays (C-contiguous float64, kept alive)."""
        return Bound(self, n, ins, outs)

    def __call__(self, n: int, ins: list, outs: list) -> None:
        """Evaluate ``n`` rows at once (see :meth:`bind`)."""
        self.bind(n, ins, outs).run()

    def interpreted(self, n, ins, outs):
        """Evaluate with casadi's interpreter (the fallback; same numbers)."""
        if n == 0:
            return
        fmap = self._maps.get(n)
        if fmap is None:
            fmap = self.f.map(f"{self.f.name()}_map{n}", "serial", n, sorted(self.shared), sorted(self.reduce), {})
            self._maps[n] = fmap
        args = [ca.DM(a.reshape(-1)) if j in self.shared else ca.DM(a.reshape(n, -1).T)
                for j, a in enumerate(ins)]
        res = fmap(*args)
        res = [res] if not isinstance(res, (list, tuple)) else res
        for j, (r, o) in enumerate(zip(res, outs)):
            v = np.asarray(ca.DM(r)).ravel(order="F")
            if j in self.reduce:
                o.reshape(-1)[:] += v
            else:
                o.reshape(-1)[:] = v


class Bound:
    """One evaluation of a :class:`RowFunction` bound to numpy memory: :meth:`run` triggers it
    (releasing the GIL while compiled code runs). ``n`` is its number of rows."""

    def __init__(self, fun: RowFunction, n: int, ins: list, outs: list):
        self.fun, self.n = fun, int(n)
        for j, a in enumerate(ins):
            want = fun.in_sizes[j] * (1 if j in fun.shared else self.n)
            if not (a.dtype == np.float64 and a.flags.c_contiguous and a.size == want):
                raise ValueError(f"input {j} of {fun.f.name()}: need {want} contiguous float64 values")
        for j, a in enumerate(outs):
            want = fun.out_sizes[j] * (1 if j in fun.reduce else self.n)
            if not (a.dtype == np.float64 and a.flags.c_contiguous and a.size == want):
                raise ValueError(f"output {j} of {fun.f.name()}: need {want} contiguous float64 values")
        self.ins, self.outs = ins, outs
        self._args = None

    def run(self) -> None:
        """Evaluate the rows; reduced outputs are added onto. Raises RuntimeError when the kernel fails."""
        fn = self.fun._compiled()
        if fn is None:
            self.fun.interpreted(self.n, self.ins, self.outs)
            return
        if self.n == 0:
            return
        if self._args is None:
            pin = (ctypes.c_void_p * max(len(self.ins), 1))(*[a.ctypes.data for a in self.ins])
            pout = (ctypes.c_void_p * max(len(self.outs), 1))(*[a.ctypes.data for a in self.outs])
            self._args = (self.n, ctypes.addressof(pin), ctypes.addressof(pout), pin, pout)
        n, a_in, a_out = self._args[:3]
        if fn(n, a_in, a_out) != 0:  # pragma: no cover
            raise RuntimeError(f"kernel {self.fun.f.name()} failed")


class RowKernels:
    """The fused and blocks kernels of one observation type (one symbolic signature)."""

    def __init__(self, obs, active=None, hot: bool = False):
        gvars = obs.global_vars()
        # variables held entirely fixed by the problem enter as constants: no Jacobian columns
        self.active = tuple(active) if active is not None else (True,) * len(gvars)
        m = obs.latent_dim
        k = obs.data().shape[1]
        self.m, self.k = m, k
        self.gdims = [v.ambient_dim for v in gvars]
        self.G = sum(v.tangent_dim for v, a in zip(gvars, self.active) if a)

        gv = [ca.SX.sym(f"g{i}", v.ambient_dim) for i, v in enumerate(gvars)]
        dg = [ca.SX.sym(f"dg{i}", v.tangent_dim if a else 0) for i, (v, a) in enumerate(zip(gvars, self.active))]
        lat = ca.SX.sym("lat", max(m, 1))
        dl = ca.SX.sym("dl", max(m, 1))
        data = ca.SX.sym("data", k)
        Lf = ca.SX.sym("L", 4)
        pad = ca.SX.sym("pad")
        L = ca.vertcat(ca.horzcat(Lf[0], Lf[1]), ca.horzcat(Lf[2], Lf[3]))

        retracted = [v.retract_sym(x, d) if a else x for v, x, d, a in zip(gvars, gv, dg, self.active)]
        res = obs.residual_sym(retracted, lat + dl if m else lat, data)
        r = L @ res
        dG = ca.vertcat(*dg)
        Jg = ca.jacobian(r, dG)
        Jl = ca.jacobian(r, dl) if m else ca.SX.zeros(2, 1)
        subs_from = dg + [dl]
        subs_to = [ca.SX.zeros(d.shape) for d in dg] + [ca.SX.zeros(dl.shape)]
        r0, Jg0, Jl0 = ca.substitute([r, Jg, Jl], subs_from, subs_to)
        if self.G == 0:  # nothing of this batch is free: one zero column keeps the shapes non-empty
            Jg0 = ca.SX.zeros(2, 1)
        self.G_out = max(self.G, 1)

        ins = gv + [lat, data, Lf, pad]
        n_g = len(gv)
        shared = range(n_g)  # globals are the same for every row of a batch
        name = "k_" + hashlib.sha1(repr((obs.signature, k, self.active)).encode()).hexdigest()[:10]

        # fused first: the solver needs it first, so its compiler starts first
        if m <= 1:
            Ngg = Jg0.T @ Jg0
            bg = Jg0.T @ r0
            cost = ca.dot(r0, r0)
            if m == 1:
                Nll = ca.dot(Jl0, Jl0) + pad
                Ngl = Jg0.T @ Jl0
                bl = ca.dot(Jl0, r0)
                S = Ngg - (Ngl @ Ngl.T) / Nll
                s = bg - Ngl * (bl / Nll)
                a = Ngl / Nll  # back substitution: dl = -(b + a . dg)
                b = bl / Nll
                # |J_t|: the effect of a unit step of t on the whitened residuals (convergence test)
                c = ca.sqrt(ca.dot(Jl0, Jl0))
                outs = [S, s, cost, a, b, c]
            else:
                outs = [Ngg, bg, cost]
            # S is symmetric: compute and sum only its upper triangle (column by column)
            outs[0] = ca.vertcat(*[outs[0][i, j] for j in range(self.G_out) for i in range(j + 1)])
            fused = ca.Function(name + "_fused", ins, [ca.densify(o) for o in outs])
            self.fused = RowFunction(fused, shared, (0, 1, 2), hot=hot)
        else:
            self.fused = None
        # dense outputs: BatchRunner binds them as dense arrays, and a structural zero (a curve that does
        # not depend on some component of its variable) would otherwise make casadi return compressed data
        blocks = ca.Function(name + "_blocks", ins, [ca.densify(r0), ca.densify(Jg0), ca.densify(Jl0)])
        # (compiled after the fused kernels and the curves' points: the solver needs those first)
        self.blocks = RowFunction(blocks, shared, (), priority=1, hot=hot)


def kernels_for(obs, active=None) -> RowKernels:
    """The (memoised) kernels of an observation's signature; ``active[i]`` False drops the Jacobian
    of global variable i (held fixed by the problem). A batch of :data:`HOT_ROWS` rows or more gets (and
    shares) kernels compiled for speed (:func:`cflags`)."""
    active = tuple(active) if active is not None else (True,) * len(obs.global_vars())
    hot = obs.n >= HOT_ROWS and "LP_CFLAGS" not in os.environ
    key = (obs.signature, obs.data().shape[1], active, hot)
    with _LOCK:
        kern = _MEMO.get(key)
    if kern is None:
        kern = RowKernels(obs, active, hot)  # (outside the lock: building it may take a while)
        with _LOCK:
            kern = _MEMO.setdefault(key, kern)
    return kern


def n_threads() -> int:
    """Threads that evaluate kernel blocks (LP_THREADS, default the number of CPUs)."""
    return max(1, int(os.environ.get("LP_THREADS", os.cpu_count() or 1)))


def _run_group(bounds):
    for b in bounds:
        b.run()


def run_buffers(bounds: list):
    """Run bound kernel evaluations (:class:`Bound`), spread over threads when together they have at
    least :data:`THREAD_MIN_ROWS` rows: compiled code runs without the GIL, and every evaluation reads
    and writes only its own memory (so the results do not depend on the number of threads)."""
    global _POOL
    total = sum(b.n for b in bounds)
    nt = min(n_threads(), len(bounds)) if total >= THREAD_MIN_ROWS else 1
    if nt <= 1:
        _run_group(bounds)
        return
    with _LOCK:
        if _POOL is None or _POOL._max_workers < nt - 1:
            _POOL = ThreadPoolExecutor(nt - 1, thread_name_prefix="lp-kernel")
    # contiguous groups of about equal rows
    groups, cur, acc, per = [], [], 0, total / nt
    for b in bounds:
        cur.append(b)
        acc += b.n
        if acc >= per * (len(groups) + 1) and len(groups) < nt - 1:
            groups.append(cur)
            cur = []
    groups.append(cur)
    futs = [_POOL.submit(_run_group, g) for g in groups[1:]]
    _run_group(groups[0])
    for f in futs:
        f.result()


class PointsKernel:
    """A per-row function (globals..., t) -> 3-vector, compiled, evaluated on numpy memory."""

    def __init__(self, f: ca.Function, key):
        self.n_g = f.n_in() - 1
        name = "p_" + hashlib.sha1(repr(key).encode()).hexdigest()[:10]
        ins = f.sx_in()
        f = ca.Function(name, ins, [f.call(ins)[0]])
        self.f = RowFunction(f, range(self.n_g), ())

    def __call__(self, values, t):
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        out = np.zeros((t.size, 3))
        g = [np.ascontiguousarray(v, dtype=float).reshape(-1) for v in values]
        self.f(t.size, g + [t], [out])
        return out


def _blocks_of(n: int) -> list:
    """Row slices of at most BLOCK_ROWS rows covering n rows (one, empty, when n is 0)."""
    return [slice(i, min(i + BLOCK_ROWS, n)) for i in range(0, max(n, 1), BLOCK_ROWS)]


class BatchRunner:
    """Evaluates one observation batch, block by block, on numpy memory bound to its kernels.

    Arrays are laid out row-major with the row index first, which is the kernels' layout (each row's
    values contiguous in casadi's column-major order).
    """

    def __init__(self, obs, kern: RowKernels):
        self.obs, self.kern = obs, kern
        n = obs.n
        self.n = n
        self.slices = _blocks_of(n)
        m1 = max(kern.m, 1)
        G = kern.G_out
        self.g = [np.zeros(d) for d in kern.gdims]
        self.lat = np.zeros((n, m1))
        self.data = np.ascontiguousarray(obs.data(), dtype=float).reshape(n, kern.k).copy()
        self.L = np.ascontiguousarray(obs.sqrt_info.reshape(n, 4), dtype=float).copy()
        self.pad = np.zeros((n, 1))
        self.weights = np.ones(n)  # IRLS weights multiply the sqrt information
        self._fused_bufs = None
        self._blocks_bufs = None
        if kern.fused is not None:
            nb = len(self.slices)
            self.S = np.zeros((nb, G * (G + 1) // 2))
            iu = [(i, j) for j in range(G) for i in range(j + 1)]  # the kernel's order
            self._iu = (np.array([i for i, _ in iu], int), np.array([j for _, j in iu], int))
            self.s = np.zeros((nb, G))
            self.cost = np.zeros((nb, 1))
            if kern.m == 1:
                self.a = np.zeros((n, G))
                self.b = np.zeros((n, 1))
                self.c = np.zeros((n, 1))

    def set_weights(self, w: np.ndarray):
        """Scale each row's sqrt information by sqrt(w) (robust reweighting); w = 1 restores it.

        A row of weight 0 is excluded: it is treated like a padding row (its latent is then inert).
        """
        w = np.asarray(w, float).reshape(self.n)
        if np.any(~np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and non-negative")
        self.weights = w
        self.L[:] = self.obs.sqrt_info.reshape(self.n, 4) * np.sqrt(w)[:, None]
        self.pad[:, 0] = (w == 0).astype(float)

    def set_state(self, gvals: list, latent: np.ndarray | None):
        """Copy the current global values and latents into the bound buffers."""
        for dst, src in zip(self.g, gvals):
            dst[:] = src
        if latent is not None and self.kern.m:
            self.lat[:] = latent

    def _bind(self, f: RowFunction, outs):
        return [f.bind(sl.stop - sl.start, self.g + [self.lat[sl], self.data[sl], self.L[sl], self.pad[sl]],
                       outs(c, sl)) for c, sl in enumerate(self.slices)]

    def fused(self):
        """Evaluate the fused kernel: returns (S (G,G), s (G,), cost); per-row a, b stay in self."""
        run_buffers(self.fused_buffers())
        return self.fused_result()

    def fused_buffers(self) -> list:
        """The fused kernel's evaluations bound to this batch's memory, one per block of rows (see
        :func:`run_buffers`); they add onto the sums, which are cleared here."""
        if self._fused_bufs is None:
            if self.kern.m == 1:
                outs = lambda c, sl: [self.S[c], self.s[c], self.cost[c], self.a[sl], self.b[sl], self.c[sl]]
            else:
                outs = lambda c, sl: [self.S[c], self.s[c], self.cost[c]]
            self._fused_bufs = self._bind(self.kern.fused, outs)
        self.S[:] = 0.0
        self.s[:] = 0.0
        self.cost[:] = 0.0
        return self._fused_bufs

    def fused_result(self):
        """(S (G,G), s (G,), cost) summed over the blocks, once the evaluations have run."""
        G, Go = self.kern.G, self.kern.G_out
        S = np.zeros((Go, Go))
        S[self._iu] = self.S.sum(0)
        S = S + np.triu(S, 1).T
        return S[:G, :G], self.s.sum(0)[:G], float(self.cost.sum())

    def blocks(self):
        """Evaluate the blocks kernel: whitened r (n,2), Jg (n,2,G), Jl (n,2,m)."""
        G, m1, n = self.kern.G_out, max(self.kern.m, 1), self.n
        if self._blocks_bufs is None:
            self.r_out = np.zeros((n, 2))
            self.Jg_out = np.zeros((n, G, 2))
            self.Jl_out = np.zeros((n, m1, 2))
            outs = lambda c, sl: [self.r_out[sl], self.Jg_out[sl], self.Jl_out[sl]]
            self._blocks_bufs = self._bind(self.kern.blocks, outs)
        _run_group(self._blocks_bufs)
        return (
            self.r_out.copy(),
            np.swapaxes(self.Jg_out[:, : self.kern.G], 1, 2).copy(),
            np.swapaxes(self.Jl_out[:, : self.kern.m], 1, 2).copy(),
        )


def prior_function(prior):
    """casadi Function (values...) -> (r, J wrt the tangents of prior.vars) for a prior (not mapped)."""
    vs = [ca.SX.sym(f"v{i}", v.ambient_dim) for i, v in enumerate(prior.vars)]
    ds = [ca.SX.sym(f"d{i}", v.tangent_dim) for i, v in enumerate(prior.vars)]
    r = prior.residual_sym([v.retract_sym(x, d) for v, x, d in zip(prior.vars, vs, ds)])
    J = ca.jacobian(r, ca.vertcat(*ds))
    r0, J0 = ca.substitute([r, J], ds, [ca.SX.zeros(d.shape) for d in ds])
    return ca.Function("prior", vs, [r0, J0])


def present_function(var, chart=None):
    """casadi Function value -> (presented quantities, d quantities / d tangent) for reports."""
    x = ca.SX.sym("x", var.ambient_dim)
    d = ca.SX.sym("d", var.tangent_dim)
    p = var.present_sym(var.retract_sym(x, d), chart)
    J = ca.jacobian(p, d)
    p0, J0 = ca.substitute([p, J], [d], [ca.SX.zeros(d.shape)])
    return ca.Function("present", [x], [p0, J0])


if __name__ == "__main__":  # pragma: no cover
    print(cache_dir(), compile_enabled(), file=sys.stderr)
