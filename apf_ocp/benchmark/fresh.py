"""One benchmark repeat in a fresh Python process: ``python -m apf_ocp.benchmark.fresh JSON``.

JSON: {"scenario": path, "set": [...], "method": "ocp"|"apf"|..., or "peer": name}.
``CHILD`` is the command the runner starts: it times the package's import first.
Prints one JSON line: import_s (apart), build_s, solve_s, total_s (build + first
solve), t_f, status, iterations, peak_rss_mb.
"""
from __future__ import annotations

import json
import resource
import sys
import time

CHILD = ("import time; t = time.perf_counter(); import apf_ocp.benchmark.fresh as f; "
         "raise SystemExit(f.main(import_s=time.perf_counter() - t))")


def main(argv=None, import_s: float = 0.0) -> int:
    """``import_s``: how long the caller took to import the package (timed apart)."""
    payload = json.loads((argv or sys.argv[1:])[0])
    from ..scenario.scenario_file import load_scenario
    tic = time.perf_counter()
    scenario = load_scenario(payload["scenario"], payload.get("set", []))
    out = {"import_s": import_s}
    if payload.get("peer"):
        from .peers import PEERS
        r = PEERS[payload["peer"]][0](scenario)
        out.update(build_s=r["build_s"], solve_s=r["solve_s"], t_f=r["t_f"], iterations=r["iterations"],
                   status="converged" if r["success"] else "not_converged", note=r.get("note", ""))
    elif payload["method"] == "ocp":
        from ..ocp import build_ocp, solve_problem
        tic = time.perf_counter()  # the build, as a closed loop's compute.build_s: the file's reading apart
        problem = build_ocp(scenario)
        out["build_s"] = time.perf_counter() - tic
        tic2 = time.perf_counter()
        sol, sols = solve_problem(problem, starts=1)
        out.update(solve_s=time.perf_counter() - tic2, t_f=sol.t_f, iterations=sum(s.iterations for s in sols),
                   status="converged" if sol.success else "not_converged")
    else:
        from ..api import solve
        from ..sim.results import finished
        r = finished(solve(scenario, payload["method"]))  # Ctrl-C: no figures
        out.update(build_s=r.compute.build_s, solve_s=r.compute.solve_s, t_f=r.t_f, iterations=r.compute.iterations,
                   status=r.status)
    out["total_s"] = out["build_s"] + out["solve_s"]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
