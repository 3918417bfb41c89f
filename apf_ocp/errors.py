"""Errors that name what is wrong in a user's input."""
from __future__ import annotations


class ScenarioError(ValueError):
    """Bad input: a scenario file, an override, a CLI option or a Python argument.

    ``source`` is the file (or ``"<python>"``, ``"--set"``, ``"<cli>"``), ``key`` the
    dotted key, ``problem`` what is wrong with it.  ``str(err)`` is the line the CLI
    prints after ``error:``.
    """

    def __init__(self, problem: str, key: str | None = None, source: str | None = None):
        self.problem = problem
        self.key = key
        self.source = source
        super().__init__(self._text())

    def _text(self) -> str:
        parts = [p for p in (self.source, self.key) if p]
        return ": ".join(parts + [self.problem])

    def located(self, source: str | None = None, prefix: str | None = None) -> "ScenarioError":
        """The same error, with the source filled in and the key prefixed."""
        key = self.key
        if prefix:
            key = f"{prefix}.{key}" if key else prefix
        return ScenarioError(self.problem, key, self.source or source)


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in the exception's chain of causes (Ctrl-C inside a
    CasADi call can surface as a SystemError)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


class CtrlC:
    """Ctrl-C (SIGINT) remembered while it is installed (in the main thread; elsewhere,
    or where SIGINT is ignored, it does nothing).  A press sets ``pressed``; with
    ``stop=True`` it also raises KeyboardInterrupt where Python's own handler would,
    which CasADi's solvers read as a request to stop (IPOPT then returns
    ``NonIpopt_Exception_Thrown`` and the KeyboardInterrupt itself is lost, so
    ``pressed`` is how the caller knows).  As a context manager it restores the
    previous handler on exit and raises KeyboardInterrupt when a press was swallowed."""

    def __init__(self, stop: bool = False, again_s: float | None = None):
        """``again_s`` [s]: after a press, raise KeyboardInterrupt again every
        ``again_s`` seconds until restored, in case a C++ call or a ``__del__`` swallowed
        it (the command line's own, which ends the process)."""
        import signal
        import threading
        self.pressed, self.stop, self.again_s, self._previous, self._timer = False, stop, again_s, None, None
        if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is not \
                signal.SIG_IGN:
            self._previous = signal.signal(signal.SIGINT, self._press)

    def _press(self, signum, frame):
        import _thread
        import threading
        self.pressed = True
        if self.again_s is not None and self._previous is not None:
            if self._timer is not None:
                self._timer.cancel()
            self._timer = threading.Timer(self.again_s, _thread.interrupt_main)
            self._timer.daemon = True
            self._timer.start()
        if self.stop:
            raise KeyboardInterrupt

    def restore(self) -> None:
        import signal
        if self._timer is not None:
            self._timer.cancel()
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def __enter__(self) -> "CtrlC":
        return self

    def __exit__(self, kind, exc, tb):
        self.restore()
        if self.pressed and (kind is None or not issubclass(kind, KeyboardInterrupt)):
            raise KeyboardInterrupt from exc
        return False


_ABANDONED = []  # the calls interruptible left running: their "finished" Events


def still_building() -> bool:
    """Whether a call abandoned by :func:`interruptible` still runs: the process must then
    end with ``os._exit``, as the interpreter's normal exit would tear CasADi down under it."""
    return not all(done.is_set() for done in _ABANDONED)


def interruptible(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, with Ctrl-C heard within 0.1 s even while ``fn`` is one
    long C++ call that releases the GIL (CasADi's ``nlpsol`` builds a large NLP's
    derivatives for seconds): in the main thread, ``fn`` runs in a daemon thread and
    this thread waits on it, so the KeyboardInterrupt is raised here at once and the
    thread, abandoned, ends with the process (:func:`still_building`)."""
    import threading
    if threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)
    box, done = {}, threading.Event()  # an Event, not Thread.join: a join that Ctrl-C interrupts marks
    # the thread as stopped while it runs on (CPython < 3.13)

    def run():
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as exc:  # handed to the caller below
            box["error"] = exc
        finally:
            done.set()
    threading.Thread(target=run, name="apf-ocp-build", daemon=True).start()
    try:
        while not done.wait(0.05):
            pass
    except BaseException:
        _ABANDONED.append(done)
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]
