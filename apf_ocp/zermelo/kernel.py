"""The compiled kernel of the time-to-go sweeps: ``sweeps.c`` built on first use, loaded with ctypes.

The C source (package data, ``apf_ocp/zermelo/sweeps.c``) is compiled with the system C compiler
(``CC``, else ``cc``) and :data:`FLAGS` into ``cache_root()/kernels/<sha256 of the source and the
flags>.so``, written to a temporary file and moved into place (``os.replace``), so a concurrent
build or a killed one never leaves a partial library.  A later process loads it from there; a
changed source is a new name, so it is built again.  Without a compiler, or when the build or the
load fails, :func:`load` returns None and warns once per process: the field is then solved in
NumPy (``hjb._numpy_sweeps``, the same numbers, slower).  ``APF_OCP_HJB_KERNEL=numpy`` asks for
the NumPy path; unset (or ``auto``) means the compiled kernel when it can be built.

Imports the standard library, NumPy and the foundation (``errors``, ``resources``).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import subprocess
import tempfile
import warnings
from importlib import resources

import numpy as np

from ..errors import ScenarioError
from ..resources import cache_root

#: the compiler flags: optimized, position-independent, plain C99, and no fused multiply-add (so each
#: expression rounds as NumPy's does; never -ffast-math)
FLAGS = ("-O2", "-shared", "-fPIC", "-std=c99", "-ffp-contract=off")
#: the environment variable that picks the path: "numpy", or "auto" (the default)
ENV = "APF_OCP_HJB_KERNEL"
#: seconds a build may take
BUILD_TIMEOUT = 120.0

_libraries: dict = {}   # path -> the loaded library, once per process
_failed: set = set()    # (path, compiler) builds that failed in this process: not tried again
_warned = False         # the NumPy fallback's warning, once per process

_F64 = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_I64 = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
_OUT_F64 = np.ctypeslib.ndpointer(dtype=np.float64, flags=("C_CONTIGUOUS", "WRITEABLE"))
_OUT_I64 = np.ctypeslib.ndpointer(dtype=np.int64, flags=("C_CONTIGUOUS", "WRITEABLE"))
_i64, _f64 = ctypes.c_int64, ctypes.c_double
_FEET_ARGS = [_i64, _i64, _i64, _i64, _F64, _F64, _F64, _F64, _F64, _F64, _F64, _F64, _F64,
              _f64, _f64, _f64, _OUT_F64, _OUT_I64, _OUT_F64, _OUT_F64]
_SWEEPS_ARGS = [_i64, _i64, _i64, _F64, _F64, _F64, _F64, _F64, _I64, _F64, _I64, _F64, _F64, _F64, _I64, _F64,
                _F64, _F64, _i64, _f64, _F64, _F64, _f64, _f64, _f64, _f64, _f64, _f64, _i64, _OUT_F64,
                ctypes.POINTER(ctypes.c_double)]


def in_background(function, *args):
    """``function(*args)`` started in a thread when the process may use more than one core, else
    run now; either way an object whose ``result()`` is its value (or raises its exception).  The
    kernel's ctypes calls release the GIL, so two of them run on two cores at once."""
    from concurrent.futures import Future, ThreadPoolExecutor  # only when a field is solved (its import: 15 ms)
    if _cores() > 1:
        pool = ThreadPoolExecutor(max_workers=1)
        try:
            return pool.submit(function, *args)
        finally:
            pool.shutdown(wait=False)
    done = Future()
    try:
        done.set_result(function(*args))
    except BaseException as exc:  # noqa: BLE001 (re-raised by result(), as a thread's would be)
        done.set_exception(exc)
    return done


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def source() -> str:
    """The kernel's C source text."""
    return resources.files("apf_ocp.zermelo").joinpath("sweeps.c").read_text()


def library_path(text: str | None = None) -> str:
    """Where the kernel built from ``text`` (default: :func:`source`) lives:
    ``cache_root()/kernels/<sha256 of the source and FLAGS>.so``."""
    text = source() if text is None else text
    key = hashlib.sha256("\0".join((text,) + FLAGS).encode()).hexdigest()
    return os.path.join(cache_root(), "kernels", f"{key}.so")


def compiler() -> list[str]:
    """The C compiler's command: ``CC`` (split like a shell word list), else ``cc``."""
    return shlex.split(os.environ.get("CC") or "cc")


def build(text: str, path: str) -> None:
    """Compile the C source ``text`` into the shared library ``path`` (atomically). Raises OSError
    (no compiler) or RuntimeError (the build failed, with the compiler's message)."""
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    fd, c_file = tempfile.mkstemp(suffix=".c", dir=folder)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    fd, so_file = tempfile.mkstemp(suffix=".so.tmp", dir=folder)
    os.close(fd)
    try:
        run = subprocess.run(compiler() + list(FLAGS) + ["-o", so_file, c_file, "-lm"], capture_output=True,
                             text=True, timeout=BUILD_TIMEOUT)
        if run.returncode != 0:
            raise RuntimeError(f"{' '.join(compiler())} exited {run.returncode}: {run.stderr.strip()[-2000:]}")
        os.replace(so_file, path)
    except subprocess.TimeoutExpired as err:
        raise RuntimeError(f"the kernel's build took over {BUILD_TIMEOUT:g} s") from err
    finally:
        for leftover in (c_file, so_file):
            if os.path.exists(leftover):
                os.remove(leftover)


def _open(path: str):
    library = ctypes.CDLL(path)
    library.apf_zermelo_feet.argtypes = _FEET_ARGS
    library.apf_zermelo_feet.restype = None
    library.apf_zermelo_sweeps.argtypes = _SWEEPS_ARGS
    library.apf_zermelo_sweeps.restype = ctypes.c_int64
    return library


def mode() -> str:
    """``APF_OCP_HJB_KERNEL``: "auto" (unset) or "numpy"; anything else is bad input."""
    value = (os.environ.get(ENV) or "auto").strip().lower()
    if value not in ("auto", "numpy"):
        raise ScenarioError(f"must be 'numpy' (the NumPy sweeps) or 'auto' (the compiled kernel when a C "
                            f"compiler builds it), got {os.environ.get(ENV)!r}", ENV, "environment")
    return value


def load():
    """The compiled kernel (a ctypes library), built on first use; None for the NumPy path (asked for
    with ``APF_OCP_HJB_KERNEL=numpy``, or no compiler, or a failed build: warned once per process)."""
    global _warned
    if mode() == "numpy":
        return None
    text = source()
    path = library_path(text)
    if path in _libraries:
        return _libraries[path]
    attempt = (path, tuple(compiler()))
    if attempt in _failed:
        return None
    try:
        if not os.path.exists(path):
            build(text, path)
        _libraries[path] = _open(path)
        return _libraries[path]
    except (OSError, RuntimeError, AttributeError) as err:
        _failed.add(attempt)
        if not _warned:
            _warned = True
            warnings.warn(f"the time-to-go field is solved in NumPy (slower): its compiled kernel could not "
                          f"be built or loaded ({err})", RuntimeWarning, stacklevel=3)
        return None


def _cone_arrays(cone):
    """``hjb.factored_cone``'s dict as the kernel's arrays: [on, goal x, goal y, current u, current v, n,
    the n + 1 speeds of the diamond-angle table], T0 at the nodes."""
    speeds = np.asarray(cone["speeds"], dtype=np.float64)
    flags = np.array([1.0 if cone["on"] else 0.0, *cone["goal"], *cone["current"], speeds.size - 1, *speeds],
                     dtype=np.float64)
    return flags, np.ascontiguousarray(cone["nodes"], dtype=np.float64)


def feet(library, axis, x, y, u, v, cost, vx, vy, cone, hx, hy, reach):
    """The feet of ``hjb._feet`` for sweep ``axis`` (0 rows, 1 columns), computed in C: a dict of
    tau, corner, sx, sy, each (ny, nx, headings) for the rows and (nx, ny, headings) for the columns
    (line by line along the sweep); ``cone``: ``hjb.factored_cone`` (T0's speeds in its table)."""
    ny, nx, nh = u.shape[0], u.shape[1], vx.size
    shape = (ny, nx, nh) if axis == 0 else (nx, ny, nh)
    out = {"tau": np.empty(shape), "corner": np.empty(shape, np.int64), "sx": np.empty(shape), "sy": np.empty(shape)}
    f64 = [np.ascontiguousarray(a, dtype=np.float64) for a in (x, y, u, v, cost, vx, vy)]
    library.apf_zermelo_feet(nx, ny, nh, axis, *f64, *_cone_arrays(cone), hx, hy, reach, out["tau"], out["corner"],
                             out["sx"], out["sy"])
    return out


def sweeps(library, T, x, y, u, v, cost, fixed, vx, vy, table, cone, hx, hy, reach, step, tol, cutoff, max_sweeps):
    """The sweeps of ``hjb._numpy_sweeps`` on ``T`` (ny, nx, float64, C-contiguous) in place, the feet
    computed in C first: (sweeps done, the last sweep's change [s]).  ``vx``, ``vy`` [m/s]: the boat's
    velocity through the water at the headings 2 pi k / headings (speed times cosine, sine); ``table``: the
    refinement's speeds (``hjb.speed_table``); ``cone``: the goal's cone factored out
    (``hjb.factored_cone``); ``reach`` [m]: the foot's longest travel."""
    if not (T.dtype == np.float64 and T.flags.c_contiguous and T.flags.writeable):
        raise ValueError("T must be a writeable C-contiguous float64 array")
    # the two axes' feet are independent: the columns' in a second thread (the call releases the GIL)
    cols = in_background(feet, library, 1, x, y, u, v, cost, vx, vy, cone, hx, hy, reach)
    rows = feet(library, 0, x, y, u, v, cost, vx, vy, cone, hx, hy, reach)
    cols = cols.result()
    f64 = [np.ascontiguousarray(a, dtype=np.float64) for a in (x, y, u, v, cost)]
    fixed = np.ascontiguousarray(fixed, dtype=np.int64)
    table = np.ascontiguousarray(table, dtype=np.float64)
    ny, nx = T.shape
    change = ctypes.c_double(np.inf)
    done = library.apf_zermelo_sweeps(nx, ny, vx.size, *f64, fixed,
                                      rows["tau"], rows["corner"], rows["sx"], rows["sy"],
                                      cols["tau"], cols["corner"], cols["sx"], cols["sy"],
                                      table, table.size - 1, (table.size - 1) / (2 * np.pi), *_cone_arrays(cone),
                                      hx, hy, reach, step, tol, cutoff, max_sweeps, T, ctypes.byref(change))
    if done < 0:
        raise MemoryError("the time-to-go kernel could not allocate its work arrays")
    return int(done), float(change.value)
