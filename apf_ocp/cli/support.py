"""The command line's shared parts: output paths checked before any work, the log
on stderr and the closed loop's progress lines."""
from __future__ import annotations

import logging
import os
import sys
import tempfile
import time

from ..errors import ScenarioError

PLOT_SUFFIXES = (".png", ".pdf", ".svg")


# ---------------------------------------------------------------- output paths, checked before any work


def probe(folder: str, option: str, path: str) -> None:
    """Create and remove a temporary file in ``folder``: the one honest test that
    it is writable (``os.access`` says yes to root, and to folders such as /proc)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".apf-ocp-probe-")
    except OSError as exc:
        raise ScenarioError(f"cannot write in folder {folder}: {exc.strerror or exc}", option, path) from None
    os.close(fd)
    os.unlink(tmp)


def check_output_path(path: str, option: str) -> None:
    """A file the run will write (atomically: a temporary file renamed over it)."""
    if os.path.isdir(path):
        raise ScenarioError("is a directory", option, path)
    if os.path.exists(path) and not os.path.isfile(path):
        raise ScenarioError("exists and is not a regular file", option, path)
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(folder):
        raise ScenarioError(f"folder {folder} does not exist", option, path)
    probe(folder, option, path)


def check_output_folder(path: str, option: str) -> None:
    """A folder the run will create if needed and write into."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise ScenarioError("exists and is not a folder", option, path)
    if os.path.isdir(path):
        probe(path, option, path)
        return
    parent = os.path.dirname(os.path.abspath(path))
    while parent and not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise ScenarioError(f"{parent} is not a folder", option, path)
    try:  # the folder would be created below parent: try that
        os.rmdir(tempfile.mkdtemp(dir=parent, prefix=".apf-ocp-probe-"))
    except OSError as exc:
        raise ScenarioError(f"cannot create a folder in {parent}: {exc.strerror or exc}", option, path) from None


def same_file(a: str, b: str) -> bool:
    if os.path.exists(a) and os.path.exists(b):
        return os.path.samefile(a, b)
    return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


# ---------------------------------------------------------------- progress


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


class _Log(logging.Handler):
    """The package's log lines (``logging.getLogger("apf_ocp")``, e.g. a long OCP build) on stderr."""
    def emit(self, record):
        log(record.getMessage())


def progress(quiet, clock=time.monotonic, interval=1.0):
    """The closed loop's progress callback ``(t, t_max)``: at most one line per
    ``interval`` seconds of wall time, with an ETA from the elapsed wall time and
    t / t_max (an upper bound: a run usually ends before t_max).  Unless ``quiet``,
    the package's INFO log lines are shown too."""
    package = logging.getLogger("apf_ocp")
    for handler in [h for h in package.handlers if isinstance(h, _Log)]:
        package.removeHandler(handler)
    if quiet:
        return None
    package.addHandler(_Log())
    package.setLevel(logging.INFO)
    state = {}

    def show(t, t_max):
        now = clock()
        if not state:  # the first call (t = 0): start the clock
            state.update(start=now, last=now, t0=t)
            return
        if now - state["last"] < interval:
            return
        state["last"] = now
        elapsed, done = now - state["start"], t - state["t0"]
        line = f"  ... t = {t:.1f} s of at most {t_max:g} s, {duration(elapsed)} elapsed"
        if done > 0 and t_max > t:
            line += f", at most ~{duration(elapsed * (t_max - t) / done)} to go"
        log(line)
    return show


