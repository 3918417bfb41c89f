"""Compile a generated export with a C compiler (the commands of its Makefile)."""
from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import time
from pathlib import Path

import casadi as ca

from ..errors import CtrlC, ScenarioError


def casadi_dir() -> str:
    """The casadi package's folder: its include/ and the solver libraries (libfatrop, ...)."""
    return os.path.dirname(ca.__file__)


def library_flag(lib: str) -> str:
    """The linker flag of a solver library: the static archives by file name."""
    return f"-l:lib{lib}.a" if lib.endswith(("stat", "static")) else f"-l{lib}"


def _lib_flags(libraries) -> list:
    flags = []
    if libraries:
        flags += [f"-L{casadi_dir()}", *map(library_flag, libraries), f"-Wl,-rpath,{casadi_dir()}"]
    return flags + ["-lm"]


def build(manifest, cc: str | None = None, cflags=None):
    """Compile ``manifest``'s export: ``bin/closed_loop`` and ``lib/lib<name>.so`` in its
    folder; returns the harness's path.  ``cc``/``cflags`` override the manifest's
    settings; the default flags are -O2, or -O1 when the law's C is larger than
    ``large_file_bytes``.  A build whose inputs are unchanged is kept."""
    out = Path(manifest.out_dir)
    s = manifest.settings
    cc = cc or s.get("cc") or "cc"
    if shutil.which(cc) is None:
        raise ScenarioError(f"no C compiler {cc!r} on this machine (install gcc or pass --cc)", "--cc", "<codegen>")
    if cflags is None:
        cflags = list(s.get("cflags") or [])
    elif isinstance(cflags, str):
        cflags = shlex.split(cflags)
    name = manifest.name
    law_bytes = manifest.files.get(f"{name}_law.c", 0)
    if not cflags:
        cflags = ["-O1" if law_bytes > s.get("large_file_bytes", 1_500_000) else "-O2"]
    key = {"cc": cc, "cflags": list(cflags), "hash": manifest.hash}
    binary, library = out / "bin" / "closed_loop", out / "lib" / f"lib{name}.so"
    if manifest.build.get("key") == key and binary.is_file() and library.is_file():
        return binary
    if manifest.build:  # the old build's key goes before its files are replaced: Ctrl-C then leaves no
        manifest.build = {}  # half-linked binary that a later build could take for that key's
        manifest.write()
    (out / "bin").mkdir(exist_ok=True)
    (out / "lib").mkdir(exist_ok=True)
    (out / "obj").mkdir(exist_ok=True)
    inc = ["-I.", f"-I{casadi_dir()}/include"]
    tic = time.perf_counter()
    sources = [f"{name}_law.c", f"{name}.c", f"{name}_plant.c", "main.c"]
    jobs = []  # compile the sources side by side: the law's C is the long one
    try:
        for src in sources:
            obj = f"obj/{Path(src).stem}.o"
            _start([cc, *cflags, "-fPIC", *inc, "-c", src, "-o", obj], out, jobs, src)
        for src, job in jobs:
            log = job.communicate()[0]
            if job.returncode != 0:
                raise RuntimeError(f"{cc} failed on {out / src}:\n{log[-4000:]}")
        compile_s = time.perf_counter() - tic
        libs = _lib_flags(manifest.libraries)
        objs = [f"obj/{Path(src).stem}.o" for src in sources]
        for cmd in ([cc, *cflags, "-shared", objs[0], "-o", str(library.relative_to(out)), *libs],
                    [cc, *cflags, *objs, "-o", str(binary.relative_to(out)), *libs]):
            _start(cmd, out, jobs, "link")
            log = jobs[-1][1].communicate()[0]
            if jobs[-1][1].returncode != 0:
                raise RuntimeError(f"linking failed: {' '.join(cmd)}\n{log[-4000:]}")
    finally:  # Ctrl-C or a failure: no compiler (cc1, as, ld) runs on, and a second Ctrl-C
        previous = _ignore_sigint()  # (the CLI repeats one) cannot cut this clean-up short
        try:
            for _, job in jobs:
                _stop(job)
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
    manifest.build = {"key": key, "cc": cc, "cflags": list(cflags), "binary": str(binary), "library": str(library),
                      "compile_s": compile_s, "total_s": time.perf_counter() - tic,
                      "binary_bytes": binary.stat().st_size}
    manifest.write()
    return binary


def _start(cmd, cwd, jobs: list, label: str) -> None:
    """Start a compiler command in its own process group (its cc1, as and ld children
    with it), stdout and stderr together, and append ``(label, job)`` to ``jobs``.  The
    terminal's Ctrl-C reaches this process alone, which stops the group (:func:`_stop`);
    a press while the job starts is raised once it is in ``jobs``."""
    with CtrlC():
        jobs.append((label, subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                             text=True, start_new_session=True)))


def _ignore_sigint():
    """Ignore SIGINT (main thread only); returns the previous handler, or None."""
    import threading
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(job: subprocess.Popen, grace_s: float = 0.5) -> None:
    """Stop ``job``'s process group if the job still runs, and reap it: SIGTERM first
    (the compiler driver then deletes its half-written output and its temporary
    files), SIGKILL after ``grace_s`` [s]."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if job.poll() is not None:
            break
        try:
            os.killpg(job.pid, sig)
        except ProcessLookupError:
            break
        try:
            job.wait(grace_s)
        except subprocess.TimeoutExpired:
            continue
    job.wait()
    if job.stdout is not None:
        job.stdout.close()


def linked_libraries(path) -> list[str]:
    """The shared libraries ``path`` needs (``ldd``), by file name."""
    run = subprocess.run(["ldd", str(path)], capture_output=True, text=True)
    names = []
    for line in run.stdout.splitlines():
        token = line.strip().split(" ")[0]
        if token and "vdso" not in token:
            names.append(os.path.basename(token))
    return names
