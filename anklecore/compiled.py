"""C code generation + compilation + caching of casadi Functions, in one place.

``compiled_function(f)`` returns a ``casadi.external`` with the same inputs, outputs and numbers as
``f``, loaded from a shared library compiled once and cached on disk. ``NativeFunction`` calls such
a library directly through ctypes (dense numpy buffers, no casadi.DM conversion) for hot loops.

Cache: ``cache_dir`` or ``$ANKLEREHAB_CACHE`` or ``~/.cache/anklerehab``. A library is keyed by the
sha256 of what determines the generated C source (the serialized Function, the derivative set, the
code generator options and the casadi version) and of the compiler and its flags, so a changed
model, parameter set or flag compiles anew and an unchanged one is loaded without compiling. The
key does not need the source itself: generating C for a large Function and its derivatives takes
seconds, which a cache hit in a fresh process should not pay. Compilation writes to a unique temporary file in the
cache directory and renames it into place (``os.replace`` is atomic): two processes that race
compile the same bytes twice and one rename wins; nobody loads a half-written library.

Derivatives. ``casadi.external`` finds derivatives in the library by name: ``fwd1_<name>``
(``f.forward(1)``), ``adj1_<name>`` (``f.reverse(1)``), ``jac_<name>`` (``f.jacobian()``) and, for
a Hessian by forward-over-reverse, ``fwd1_adj1_<name>``. Without them the external cannot be
differentiated, so a Function used inside an NLP needs ``derivatives="reverse"`` (gradients only,
e.g. with a quasi-Newton Hessian) or ``"all"`` (exact Hessians too).

No working C compiler (none on PATH, or it fails): ``compiled_function`` returns ``f`` itself (same
numbers, slower) and :func:`note_fallback` logs a notice, once per process; ``compile_library`` and
``NativeFunction.build`` raise :class:`CompileError` and their callers fall back the same way. The
compiler is ``compiler=``, else ``$ANKLEREHAB_CC``, else :data:`COMPILER`.
"""
from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence, Union

import casadi as ca
import numpy as np

from anklecore.errors import SolverError

log = logging.getLogger(__name__)

CACHE_ENV = "ANKLEREHAB_CACHE"
CC_ENV = "ANKLEREHAB_CC"  # the C compiler to use (e.g. clang, or a nonexistent one to test the fallback)
# Overrides every optimisation level (e.g. "-O0" in the test suite, where compile time dominates).
OPT_ENV = "ANKLEREHAB_COMPILE_OPT"
COMPILER = "gcc"  # module attribute so tests (and users) can point it elsewhere
DERIVATIVES = (False, "forward", "reverse", "all")


class CompileError(SolverError):
    """No working C compiler, or it failed on the generated code."""


class NotCompiledYet(CompileError):
    """A library asked for with ``cached_only=True`` is not in the cache."""


_fallback_noted = False


def note_fallback(what: str, exc: Exception) -> None:
    """Log that ``what`` runs through casadi's own evaluation because compiling failed: a notice
    the first time in a process (the same holds for every later compiled path), a debug line after."""
    global _fallback_noted
    if not _fallback_noted:
        _fallback_noted = True
        log.info("no working C compiler (%s): using casadi's own evaluation instead of generated C code "
                 "(same results, slower); a C compiler (gcc, or $%s) makes these commands faster", exc, CC_ENV)
    log.debug("%s: casadi evaluation instead of compiled code (%s)", what, exc)


def cache_directory(cache_dir: str | os.PathLike | None = None) -> Path:
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "anklerehab"


@dataclass(frozen=True)
class CustomDerivatives:
    """Hand-built derivative Functions to generate next to ``f`` instead of casadi's own, each named
    as ``casadi.external`` looks it up (e.g. ``adj1_<name>`` with the signature of ``f.reverse(1)``).
    ``build`` is only called when the library is not cached; ``key`` must change whenever what
    ``build`` returns for the same ``f`` could change (e.g. a hash of the code that builds it)."""

    key: str
    build: Callable[[], Sequence[ca.Function]]


#: False, "forward", "reverse", "all" (see the module docstring) or hand-built ones
Derivatives = Union[bool, str, CustomDerivatives]


def derivative_functions(f: ca.Function, derivatives: Derivatives = False) -> list[ca.Function]:
    """The functions generated next to ``f``, named as ``casadi.external`` looks them up."""
    if isinstance(derivatives, CustomDerivatives):
        functions = list(derivatives.build())
        for d in functions:
            if not isinstance(d, ca.Function) or not d.name().endswith("_" + f.name()):
                raise ValueError(f"custom derivative {d!r}: need a casadi.Function named <kind>_{f.name()}")
        return functions
    if derivatives not in DERIVATIVES:
        raise ValueError(f"derivatives = {derivatives!r}: allowed {DERIVATIVES}")
    if not derivatives:
        return []
    if derivatives == "forward":
        return [f.forward(1)]
    if derivatives == "reverse":
        return [f.reverse(1)]
    adj = f.reverse(1)
    return [f.forward(1), adj, f.jacobian(), adj.forward(1)]


def generate_source(f: ca.Function, derivatives: Derivatives = False, codegen: dict | None = None) -> str:
    """C source of ``f`` and its derivative functions (one translation unit). ``codegen``: extra
    ``casadi.CodeGenerator`` options, e.g. ``{"avoid_stack": True}`` for Functions of ~10^5
    instructions (tens of thousands of stack locals make gcc take minutes and gigabytes)."""
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False, **(codegen or {})})
    cg.add(f)
    for d in derivative_functions(f, derivatives):
        cg.add(d)
    return cg.dump()


def _flags(opt: str, flags: Sequence[str] | None) -> list[str]:
    fl = list(flags) if flags is not None else [opt, "-fPIC", "-shared"]
    override = os.environ.get(OPT_ENV)
    if override:
        fl = [override if f.startswith("-O") else f for f in fl]
    return fl


def _compile_source(source: str, lib: Path, cc: str, compiler: str, flags: Sequence[str], name: str,
                    link: Sequence[str] = ()) -> Path:
    """Compile C ``source`` into the shared library ``lib``: a unique temporary file in its folder,
    renamed into place (atomic: concurrent callers never load a half-written library)."""
    d = lib.parent
    d.mkdir(parents=True, exist_ok=True)
    fd, src = tempfile.mkstemp(suffix=".c", prefix=f".{name}_", dir=d)
    tmp_lib = src[:-2] + ".so"
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        res = subprocess.run([cc, *flags, src, "-o", tmp_lib, *link, "-lm"], capture_output=True, text=True)
        if res.returncode != 0:
            raise CompileError(f"{name}: {compiler} failed: {res.stderr.strip()[:500]}")
        os.replace(tmp_lib, lib)
    finally:
        for p in (src, tmp_lib):
            try:
                os.unlink(p)
            except FileNotFoundError:
                pass
    return lib


def compile_library(f: ca.Function, *, derivatives: Derivatives = False, opt: str = "-O1",
                    cache_dir: str | os.PathLike | None = None, compiler: str | None = None,
                    flags: Sequence[str] | None = None, codegen: dict | None = None) -> Path:
    """Path of the cached shared library holding ``f`` (and its derivatives); compiled when it is
    not in the cache yet. ``flags`` replaces ``[opt, -fPIC, -shared]`` when given.
    Raises :class:`CompileError` when there is no compiler or it fails."""
    compiler = compiler or os.environ.get(CC_ENV) or COMPILER
    cc = shutil.which(compiler)  # looked up per call: tests monkeypatch shutil.which
    if cc is None:
        raise CompileError(f"{f.name()}: {compiler} not found on PATH; use the casadi.Function directly")
    fl = _flags(opt, flags)
    if isinstance(derivatives, CustomDerivatives):
        derivative_key = "custom:" + derivatives.key
    else:
        derivative_functions(f, derivatives)  # validates the option before anything is cached
        derivative_key = str(derivatives)
    h = hashlib.sha256(f.serialize().encode())
    h.update("\0".join([derivative_key, repr(sorted((codegen or {}).items())), compiler, *fl,
                        ca.CasadiMeta.version()]).encode())
    d = cache_directory(cache_dir)
    lib = d / f"{f.name()}_{h.hexdigest()[:20]}.so"
    if lib.exists():
        log.debug("%s: compiled library from the cache %s", f.name(), lib)
        return lib
    # one-off and possibly minutes long for the model's large functions: tell the person waiting
    log.info("compiling %s once (cached in %s)", f.name(), d)
    source = generate_source(f, derivatives, codegen)
    return _compile_source(source, lib, cc, compiler, fl, f.name())


def compile_generated(name: str, key: str, generate: Callable[[], str], *, link: Sequence[str | os.PathLike] = (),
                      opt: str = "-O1", cache_dir: str | os.PathLike | None = None,
                      compiler: str | None = None, cached_only: bool = False,
                      extra_flags: Sequence[str] = ()) -> Path:
    """Path of the cached shared library ``<name>_<hash>.so`` of the C source ``generate()``, keyed by
    ``key`` (which must change whenever the source would: the caller hashes what determines it, so a
    cache hit needs neither the symbolic build nor the code generation), the compiler and its flags.
    ``link``: shared libraries the generated code calls into (e.g. ``casadi.external`` functions of
    another library; recorded by path, loaded with this one). ``extra_flags``: appended to the
    compiler flags (e.g. -fopenmp), part of the key. Atomic like :func:`compile_library`.
    Raises :class:`CompileError` when there is no compiler or it fails, :class:`NotCompiledYet` when
    ``cached_only`` and the library is not in the cache (nothing is generated or compiled)."""
    compiler = compiler or os.environ.get(CC_ENV) or COMPILER
    cc = shutil.which(compiler)
    if cc is None:
        raise CompileError(f"{name}: {compiler} not found on PATH")
    fl = _flags(opt, None) + list(extra_flags)
    link = [str(Path(lib).resolve()) for lib in link]
    h = hashlib.sha256("\0".join([key, compiler, *fl, *link, ca.CasadiMeta.version()]).encode())
    d = cache_directory(cache_dir)
    lib = d / f"{name}_{h.hexdigest()[:20]}.so"
    if lib.exists():
        log.debug("%s: compiled library from the cache %s", name, lib)
        return lib
    if cached_only:
        raise NotCompiledYet(f"{name}: not compiled yet ({lib.name} is not in {d})")
    log.info("compiling %s once (cached in %s)", name, d)
    source = generate()
    return _compile_source(source, lib, cc, compiler, fl, name, link)


#: the folder holding the top-level packages (the repository, or site-packages for a wheel)
PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def source_digest(paths: Sequence[str]) -> str:
    """SHA-256 of the package's source files ``paths`` (relative to :data:`PACKAGE_ROOT`), names
    included: the code part of a compiled library's cache key."""
    h = hashlib.sha256()
    for rel in paths:
        h.update(rel.encode() + b"\0" + (PACKAGE_ROOT / rel).read_bytes())
    return h.hexdigest()


#: set to 0 to build every object afresh instead of loading it from the cache (cached_object)
OBJECT_CACHE_ENV = "ANKLEREHAB_OBJECT_CACHE"


def cached_object(name: str, key: str, build: Callable[[], Any], cache_dir: str | os.PathLike | None = None) -> Any:
    """``build()``'s result, pickled in the cache as ``<name>_<key[:20]>.pickle`` and loaded from it
    by later calls (a new process) with the same ``key``, which must change whenever ``build()``'s
    result could (the caller hashes its inputs and code). Written atomically; an unreadable entry
    is rebuilt. ``$ANKLEREHAB_OBJECT_CACHE=0``: always build (nothing read or written)."""
    import pickle

    if os.environ.get(OBJECT_CACHE_ENV, "1") == "0":
        return build()
    d = cache_directory(cache_dir)
    path = d / f"{name}_{key[:20]}.pickle"
    try:
        with open(path, "rb") as fh:
            obj = pickle.load(fh)
        log.debug("%s: loaded from the cache %s", name, path)
        return obj
    except FileNotFoundError:
        pass
    except Exception as exc:  # a truncated or stale entry: build it again
        log.debug("%s: cache entry %s unreadable (%s), rebuilding", name, path, exc)
    obj = build()
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".pickle", prefix=f".{name}_", dir=d)
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except Exception as exc:  # noqa: BLE001  the cache is an optimisation only (casadi raises a bare
        # Exception for an SX object that something cached on the model, e.g. a symbolic helper)
        log.debug("%s: not cached (%s)", name, exc)
    return obj


def compiled_function(f: ca.Function, *, derivatives: Derivatives = False, opt: str = "-O1",
                      cache_dir: str | os.PathLike | None = None, codegen: dict | None = None) -> ca.Function:
    """``casadi.external`` of ``f`` from the cached library (see the module docstring); ``f``
    itself (with a logged notice, :func:`note_fallback`) when no C compiler works here."""
    try:
        lib = compile_library(f, derivatives=derivatives, opt=opt, cache_dir=cache_dir, codegen=codegen)
    except CompileError as exc:
        note_fallback(f.name(), exc)
        return f
    return ca.external(f.name(), str(lib))


def densified(fn: ca.Function) -> ca.Function:
    """``fn`` with dense outputs and SX inside (what NativeFunction's flat buffers need)."""
    xin = fn.mx_in()
    return ca.Function(fn.name() + "_dense", xin, [ca.densify(o) for o in fn.call(xin)],
                       fn.name_in(), fn.name_out()).expand()


class NativeFunction:
    """Direct ctypes call of a code-generated CasADi Function (no casadi.DM conversion): dense
    numpy inputs in, dense numpy outputs (column-major shapes as in CasADi) out. A few microseconds
    per call; for real-time loops. Build with ``NativeFunction.build(fn)``.

    Hot loops may skip ``__call__``'s copies: write into ``inputs`` (flat, column-major), call
    ``evaluate()`` and read ``output_views`` (overwritten by the next call)."""

    def __init__(self, fn: ca.Function, library: str | os.PathLike) -> None:
        self.fn = fn
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise CompileError(f"NativeFunction: input {i} of {fn.name()} is sparse")
        if not all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out())):
            raise CompileError(f"NativeFunction: {fn.name()} has sparse outputs; densify them first")
        self._lib = ctypes.CDLL(str(library))
        self._f = getattr(self._lib, fn.name())
        self._f.restype = ctypes.c_int
        dbl_p = ctypes.POINTER(ctypes.c_double)
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self.output_shapes = [fn.size_out(i) for i in range(fn.n_out())]
        self.output_views = [r.reshape(s, order="F") for r, s in zip(self.outputs, self.output_shapes)]
        # the buffers are allocated once; the C function gets pointers to them
        self._arg = (dbl_p * max(1, fn.sz_arg()))(*[a.ctypes.data_as(dbl_p) for a in self.inputs])
        self._res = (dbl_p * max(1, fn.sz_res()))(*[r.ctypes.data_as(dbl_p) for r in self.outputs])
        self._iw = (ctypes.c_longlong * max(1, fn.sz_iw()))()  # casadi_int = long long
        self._w = (ctypes.c_double * max(1, fn.sz_w()))()
        self.raw_args = (self._arg, self._res, self._iw, self._w, 0)
        self.raw_call = self._f

    @classmethod
    def build(cls, fn: ca.Function, directory: str | os.PathLike | None = None, *,
              opt: str = "-O2") -> "NativeFunction":
        """Densify ``fn``, compile it (cached in ``directory`` or the default cache) and load it."""
        dense = densified(fn)
        return cls(dense, compile_library(dense, opt=opt, cache_dir=directory))

    def evaluate(self) -> list[np.ndarray]:
        """Evaluate with the current contents of ``inputs``; returns ``output_views``."""
        if self._f(*self.raw_args) != 0:
            raise SolverError(f"{self.fn.name()}: native evaluation failed")
        return self.output_views

    def __call__(self, *args: Any) -> list[np.ndarray]:
        for buf, a in zip(self.inputs, args):
            buf[:] = np.ravel(a, order="F")
        self.evaluate()
        return [v.copy() for v in self.output_views]


__all__ = ["CACHE_ENV", "CC_ENV", "COMPILER", "OBJECT_CACHE_ENV", "CompileError", "NativeFunction", "cache_directory",
           "cached_object", "compile_generated",
           "compile_library",
           "compiled_function", "densified", "derivative_functions", "generate_source", "note_fallback"]
