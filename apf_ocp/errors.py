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
