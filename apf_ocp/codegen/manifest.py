"""An export's manifest: what was generated, from what, and a hash to reuse it by.

As acados does, an export is reused only when its hash is equal: the hash
covers the resolved scenario (every setting, and the current's and potential's
expressions as CasADi traced them, so a Python callable counts by what it
computes), the method, the codegen settings, the CasADi and apf-ocp versions
the C templates and the package's own source.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from ..fingerprint import plain, source_digest, tree
from ..world.gridded import grid_fields
from ..model.model import compile_model
from ..sim.results import write_text_atomic
from ..version import __version__

TEMPLATES = Path(__file__).with_name("templates")
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class CodegenSettings:
    """How to generate and build an export.

    ``name`` prefixes every C symbol and file (a C identifier); ``solver`` is the
    RH and OCP NLP solver (fatrop, or sqpmethod with ``qpsol`` qrqp, daqp or
    osqp; None: the scenario's ``hybrid.solver`` / ``ocp.solver`` and ``hybrid.qpsol``,
    fatrop where it says ipopt, see :func:`apf_ocp.codegen.scenario_solver`); ``cc`` and
    ``cflags`` the compiler and its flags (-O2 by default, -O1 when the law's C passes
    ``large_file_bytes``: gcc takes 30 s at -O2 on the 1.9 MB of the sailboat hybrid, 13 s
    at -O1).
    """
    name: str = ""
    solver: str | None = None
    qpsol: str | None = None
    cc: str = "cc"
    cflags: tuple = ()
    large_file_bytes: int = 1_500_000


@dataclass
class Manifest:
    """What ``generate`` wrote (``manifest.json`` in ``out_dir``); ``reused`` when the
    export on disk had the same hash and was kept; ``binary``/``library`` once built."""
    out_dir: Path
    name: str
    method: str
    hash: str
    scenario: str
    settings: dict
    files: dict
    functions: dict
    libraries: list
    casadi_version: str
    apf_ocp_version: str
    notes: dict = field(default_factory=dict)
    build: dict = field(default_factory=dict)
    generate_s: float = 0.0
    reused: bool = False

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["out_dir"] = str(self.out_dir)
        d.pop("reused")
        return d

    def write(self) -> None:
        text = json.dumps(self.to_dict(), indent=2, default=plain)
        write_text_atomic(self.out_dir / MANIFEST, text + "\n")

    @classmethod
    def read(cls, out_dir) -> "Manifest | None":
        path = Path(out_dir) / MANIFEST
        try:
            d = json.loads(path.read_text())
            d["out_dir"] = Path(out_dir)
            return cls(**d)
        except (OSError, ValueError, TypeError):
            return None

    @property
    def binary(self) -> Path | None:
        b = self.build.get("binary")
        return Path(b) if b else None

    @property
    def library(self) -> Path | None:
        b = self.build.get("library")
        return Path(b) if b else None

    def complete(self) -> bool:
        """Every generated file is still there."""
        return all((self.out_dir / f).is_file() for f in self.files)


def scenario_fingerprint(scenario) -> dict:
    """The resolved scenario as data, with the traced current and potential."""
    model = compile_model(scenario)
    r, t = ca.SX.sym("r", 2), ca.SX.sym("t")
    # a current as traced (a callable counts by what it computes); a grid's values are in its digest
    traced = {name: ("grid" if grid_fields(f) else str(fn(r, t)))
              for name, f, fn in (("current", scenario.current, model.current),
                                  ("planner_current", scenario.planner_current, model.planner_current))}
    return {"scenario": tree(scenario), **traced, "phi": str(model.phi(r))}


def export_hash(scenario, method: str, settings: CodegenSettings) -> str:
    """The hash an export is reused by (see the module docstring)."""
    templates = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(TEMPLATES.iterdir())
                 if p.is_file()}
    own = source_digest()  # any change to the code that builds the Functions
    payload = {"scenario": scenario_fingerprint(scenario), "method": method,
               "settings": {k: v for k, v in dataclasses.asdict(settings).items() if k not in ("cc", "cflags")},
               "casadi": ca.__version__, "apf_ocp": __version__, "templates": templates, "code": own}
    text = json.dumps(payload, sort_keys=True, default=plain)
    return hashlib.sha256(text.encode()).hexdigest()
