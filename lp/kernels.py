"""Symbolic residual kernels: casadi builds the exact Jacobians, gcc compiles them.

For an observation type the kernel of one row takes

    (global ambient values..., latent, data, sqrt_info (4, row-major 2x2), pad)

and whitens the residual ``r = L · (q_pred − q_obs)``. The Jacobians are taken with respect to the
*tangent* increments of the globals and of the latent, at zero increment (lp.variables).

Two kernels per observation type, both mapped over fixed-size chunks of rows:

- **fused** (latent dim 0 or 1): sums, inside compiled code, each row's contribution to the
  reduced (Schur-complemented) normal matrix and gradient, and returns per row only what the
  back-substitution of its latent needs. Rows never leave C as Jacobians.
- **blocks**: returns each row's whitened residual and Jacobian blocks, for tie points (whose
  latent spans several rows) and for the final statistics (redundancy numbers).

A padding row has ``pad = 1`` and zero ``sqrt_info``; it contributes nothing.

Compiled kernels are cached on disk by the hash of their C source (``LP_CACHE_DIR``, default
``~/.cache/lp``). Set ``LP_COMPILE=0``, or lack a C compiler, to run casadi's interpreter instead
(same numbers, a few times slower).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = [
    "RowKernels", "kernels_for", "run_buffers", "PointsKernel", "BatchRunner", "prior_function",
    "present_function",
]

CHUNK = 512

_LOCK = threading.Lock()
_MEMO: dict = {}


def cache_dir() -> Path:
    """Where compiled kernels are kept."""
    return Path(os.environ.get("LP_CACHE_DIR", Path.home() / ".cache" / "lp"))


def compile_enabled() -> bool:
    """True when kernels are compiled to C (LP_COMPILE != 0 and a C compiler is found)."""
    return os.environ.get("LP_COMPILE", "1") != "0" and shutil.which(os.environ.get("CC", "gcc")) is not None


def _compile(f: ca.Function) -> ca.Function:
    """Generate C for ``f``, compile it once (cached by source hash) and load it with casadi.external."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
        cg.add(f)
        cg.generate(tmp + os.sep)
        src = Path(tmp, f"{f.name()}.c").read_text()
    digest = hashlib.sha1((src + ca.__version__ + " ".join(_cflags())).encode()).hexdigest()[:16]
    out = cache_dir() / f"{f.name()}_{digest}.so"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            c_file = Path(tmp, "k.c")
            c_file.write_text(src)
            # a name of this process's own next to the cache entry, renamed onto it in one step: processes
            # that compile the same kernel at once (pytest-xdist workers on an empty cache) each install
            # a whole file, and none reads a half-written one
            fd, so_tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".so.tmp", dir=out.parent)
            os.close(fd)
            try:
                cmd = [os.environ.get("CC", "gcc"), *_cflags(), "-fPIC", "-shared", "-o", so_tmp, str(c_file), "-lm"]
                res = subprocess.run(cmd, capture_output=True, text=True)
                if res.returncode != 0:
                    raise RuntimeError(f"compiling kernel {f.name()} failed: {res.stderr[:500]}")
                os.replace(so_tmp, out)
            finally:
                if os.path.exists(so_tmp):
                    os.unlink(so_tmp)
    return ca.external(f.name(), str(out))


def _cflags() -> list:
    """Optimisation flags for the kernels (LP_CFLAGS, default -O3)."""
    return os.environ.get("LP_CFLAGS", "-O3").split()


def maybe_compile(f: ca.Function) -> ca.Function:
    """Compiled version of ``f`` when compilation is enabled and works, else ``f`` itself."""
    if not compile_enabled():
        return f
    try:
        return _compile(f)
    except Exception as exc:  # no compiler, read-only cache...
        warnings.warn(f"lp: running kernel {f.name()} interpreted ({exc})", RuntimeWarning, stacklevel=2)
        return f


class RowKernels:
    """The fused and blocks kernels of one observation type (one symbolic signature)."""

    def __init__(self, obs, active=None, chunk: int = CHUNK):
        gvars = obs.global_vars()
        # variables held entirely fixed by the problem enter as constants: no Jacobian columns
        self.active = tuple(active) if active is not None else (True,) * len(gvars)
        m = obs.latent_dim
        k = obs.data().shape[1]
        self.m, self.k, self.chunk = m, k, chunk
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
        shared = list(range(n_g))  # globals are the same for every row of a batch
        name = "k_" + hashlib.sha1(repr((obs.signature, self.active)).encode()).hexdigest()[:10]

        # dense outputs: BatchRunner binds them as dense arrays, and a structural zero (a curve that does
        # not depend on some component of its variable) would otherwise make casadi return compressed data
        blocks = ca.Function(name + "_blocks", ins, [ca.densify(r0), ca.densify(Jg0), ca.densify(Jl0)])
        self.blocks = maybe_compile(blocks.map(name + "_blocks_map", "serial", chunk, shared, []))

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
                reduce_out = [0, 1, 2]
            else:
                outs = [Ngg, bg, cost]
                reduce_out = [0, 1, 2]
            # S is symmetric: compute and sum only its upper triangle (column by column)
            outs[0] = ca.vertcat(*[outs[0][i, j] for j in range(self.G_out) for i in range(j + 1)])
            fused = ca.Function(name + "_fused", ins, [ca.densify(o) for o in outs])
            self.fused = maybe_compile(fused.map(name + "_fused_map", "serial", chunk, shared, reduce_out))
        else:
            self.fused = None


def kernels_for(obs, active=None) -> RowKernels:
    """The (memoised) kernels of an observation's signature; ``active[i]`` False drops the Jacobian
    of global variable i (held fixed by the problem)."""
    active = tuple(active) if active is not None else (True,) * len(obs.global_vars())
    key = (obs.signature, obs.data().shape[1], CHUNK, active)
    with _LOCK:
        kern = _MEMO.get(key)
        if kern is None:
            kern = RowKernels(obs, active)
            _MEMO[key] = kern
    return kern


def _mv(a: np.ndarray):
    return memoryview(a.reshape(-1))


def n_threads() -> int:
    """Threads that evaluate kernel chunks (LP_THREADS, default the number of CPUs)."""
    return max(1, int(os.environ.get("LP_THREADS", os.cpu_count() or 1)))


MIN_CHUNKS_PER_THREAD = 4
_POOL = None


def _run_group(bufs):
    for buf, trig, _ in bufs:
        trig()
        if buf.ret() != 0:  # pragma: no cover
            raise RuntimeError("kernel evaluation failed")


def run_buffers(bufs: list):
    """Trigger bound kernel buffers, split over threads: casadi releases the GIL while a compiled
    kernel runs, and every chunk reads and writes only its own memory."""
    global _POOL
    nt = min(n_threads(), len(bufs) // MIN_CHUNKS_PER_THREAD)
    if nt <= 1:
        _run_group(bufs)
        return
    with _LOCK:
        if _POOL is None or _POOL._max_workers < nt - 1:
            from concurrent.futures import ThreadPoolExecutor

            _POOL = ThreadPoolExecutor(nt - 1, thread_name_prefix="lp-kernel")
    k = -(-len(bufs) // nt)
    futs = [_POOL.submit(_run_group, bufs[i * k:(i + 1) * k]) for i in range(1, nt)]
    _run_group(bufs[:k])
    for f in futs:
        f.result()


class PointsKernel:
    """A per-row function (globals..., t) -> 3-vector mapped over chunks, compiled, called on numpy memory."""

    def __init__(self, f: ca.Function, key, chunk: int = CHUNK):
        self.chunk = chunk
        self.n_g = f.n_in() - 1
        name = "p_" + hashlib.sha1(repr(key).encode()).hexdigest()[:10]
        self.f = maybe_compile(f.map(name + "_map", "serial", chunk, list(range(self.n_g)), []))

    def __call__(self, values, t):
        n, ch = t.size, self.chunk
        n_chunks = max(1, -(-n // ch))
        tp = np.zeros(n_chunks * ch)
        tp[:n] = t
        out = np.zeros((n_chunks * ch, 3))
        g = [np.ascontiguousarray(v, dtype=float) for v in values]
        keep = [_mv(a) for a in g]
        buf, trig = self.f.buffer()
        for i, mv in enumerate(keep):
            buf.set_arg(i, mv)
        for c in range(n_chunks):
            sl = slice(c * ch, (c + 1) * ch)
            mt, mo = _mv(tp[sl]), _mv(out[sl])
            buf.set_arg(self.n_g, mt)
            buf.set_res(0, mo)
            trig()
        return out[:n]


class BatchRunner:
    """Evaluates one observation batch chunk by chunk on numpy memory bound to casadi buffers.

    Arrays are laid out row-major with the row index first, which is exactly casadi's column-major
    layout of the mapped (horizontally stacked) inputs and outputs.
    """

    def __init__(self, obs, kern: RowKernels):
        self.obs, self.kern = obs, kern
        n, ch = obs.n, kern.chunk
        self.n = n
        self.n_chunks = max(1, -(-n // ch))
        npad = self.n_chunks * ch
        m1 = max(kern.m, 1)
        G = kern.G_out
        self.g = [np.zeros(d) for d in kern.gdims]
        self.lat = np.zeros((npad, m1))
        self.data = np.zeros((npad, kern.k))
        self.L = np.zeros((npad, 4))
        self.pad = np.ones((npad, 1))
        d = obs.data()
        self.data[:n] = d
        self.data[n:] = d[0] if n else 0.0
        self.L[:n] = obs.sqrt_info.reshape(n, 4)
        self.pad[:n] = 0.0
        self.weights = np.ones(n)  # IRLS weights multiply the sqrt information
        self._fused_bufs = None
        self._blocks_bufs = None
        if kern.fused is not None:
            self.S = np.zeros((self.n_chunks, G * (G + 1) // 2))
            iu = [(i, j) for j in range(G) for i in range(j + 1)]  # the kernel's order
            self._iu = (np.array([i for i, _ in iu], int), np.array([j for _, j in iu], int))
            self.s = np.zeros((self.n_chunks, G))
            self.cost = np.zeros((self.n_chunks, 1))
            if kern.m == 1:
                self.a = np.zeros((npad, G))
                self.b = np.zeros((npad, 1))
                self.c = np.zeros((npad, 1))

    def set_weights(self, w: np.ndarray):
        """Scale each row's sqrt information by sqrt(w) (robust reweighting); w = 1 restores it.

        A row of weight 0 is excluded: it is treated like a padding row (its latent is then inert).
        """
        w = np.asarray(w, float).reshape(self.n)
        if np.any(~np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and non-negative")
        self.weights = w
        self.L[: self.n] = self.obs.sqrt_info.reshape(self.n, 4) * np.sqrt(w)[:, None]
        self.pad[: self.n, 0] = (w == 0).astype(float)

    def set_state(self, gvals: list, latent: np.ndarray | None):
        """Copy the current global values and latents into the bound buffers."""
        for dst, src in zip(self.g, gvals):
            dst[:] = src
        if latent is not None and self.kern.m:
            self.lat[: self.n] = latent
            self.lat[self.n :] = latent[0] if self.n else 0.0

    def _bind(self, f, outs):
        bufs = []
        ch = self.kern.chunk
        for c in range(self.n_chunks):
            sl = slice(c * ch, (c + 1) * ch)
            buf, trig = f.buffer()
            keep = []
            for i, arr in enumerate(self.g + [self.lat[sl], self.data[sl], self.L[sl], self.pad[sl]]):
                mv = _mv(arr)
                buf.set_arg(i, mv)
                keep.append(mv)
            for i, arr in enumerate(outs(c, sl)):
                mv = _mv(arr)
                buf.set_res(i, mv)
                keep.append(mv)
            bufs.append((buf, trig, keep))
        return bufs

    def fused(self):
        """Evaluate the fused kernel: returns (S (G,G), s (G,), cost); per-row a, b stay in self."""
        run_buffers(self.fused_buffers())
        return self.fused_result()

    def fused_buffers(self) -> list:
        """The fused kernel's buffers bound to this batch's memory, one per chunk (see :func:`run_buffers`)."""
        if self._fused_bufs is None:
            if self.kern.m == 1:
                outs = lambda c, sl: [self.S[c], self.s[c], self.cost[c], self.a[sl], self.b[sl], self.c[sl]]
            else:
                outs = lambda c, sl: [self.S[c], self.s[c], self.cost[c]]
            self._fused_bufs = self._bind(self.kern.fused, outs)
        return self._fused_bufs

    def fused_result(self):
        """(S (G,G), s (G,), cost) summed over the chunks, once the buffers have run."""
        G, Go = self.kern.G, self.kern.G_out
        S = np.zeros((Go, Go))
        S[self._iu] = self.S.sum(0)
        S = S + np.triu(S, 1).T
        return S[:G, :G], self.s.sum(0)[:G], float(self.cost.sum())

    def blocks(self):
        """Evaluate the blocks kernel: whitened r (n,2), Jg (n,2,G), Jl (n,2,m)."""
        ch, G, m1 = self.kern.chunk, self.kern.G_out, max(self.kern.m, 1)
        npad = self.n_chunks * ch
        if self._blocks_bufs is None:
            self.r_out = np.zeros((npad, 2))
            self.Jg_out = np.zeros((npad, G, 2))
            self.Jl_out = np.zeros((npad, m1, 2))
            outs = lambda c, sl: [self.r_out[sl], self.Jg_out[sl], self.Jl_out[sl]]
            self._blocks_bufs = self._bind(self.kern.blocks, outs)
        for buf, trig, _ in self._blocks_bufs:
            trig()
        n = self.n
        return (
            self.r_out[:n].copy(),
            np.swapaxes(self.Jg_out[:n, : self.kern.G], 1, 2).copy(),
            np.swapaxes(self.Jl_out[:n, : self.kern.m], 1, 2).copy(),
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
