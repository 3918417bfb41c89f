"""The Table 3.1 sailboat's minimum-time OCP in rockit alone: the peer process that
benchmarks/process_timing.py times against a whole ``apf-ocp solve`` process.

    python benchmarks/rockit_sailboat.py SCENARIO.toml NODES

It reads the scenario file with tomllib and loads apf_ocp/benchmark/rockit_ocp.py by its path
(the ``rockit`` peer's own OCP, with no import of apf_ocp, so the process pays only for rockit,
CasADi and NumPy), solves, and prints one JSON line: t_f [s], success, build_s, solve_s.
"""
from __future__ import annotations

import importlib.util
import json
import sys
import tomllib
from pathlib import Path

MODULE = Path(__file__).resolve().parents[1] / "apf_ocp" / "benchmark" / "rockit_ocp.py"


def main(path: str, nodes: int) -> int:
    spec = importlib.util.spec_from_file_location("rockit_ocp", MODULE)
    rockit_ocp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rockit_ocp)
    with open(path, "rb") as fh:
        params = rockit_ocp.params_from_toml(tomllib.load(fh))
    out = rockit_ocp.rockit_sailboat(params, nodes)
    print(json.dumps(out))
    return 0 if out["success"] else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], int(sys.argv[2])))
