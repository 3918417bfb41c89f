"""Our first solve in a fresh process, build included (imports apart), for the
rockit comparison: prints one JSON line."""
import json
import sys
import time

import apf_ocp  # noqa: F401  (imports apart, as for rockit)
from apf_ocp.ocp import build_ocp, solve_problem
from apf_ocp.resources import problem_path
from apf_ocp.scenario_file import load_scenario

nodes = int(sys.argv[1]) if len(sys.argv) > 1 else 30
tic = time.perf_counter()
scenario = load_scenario(problem_path("thesis/sailboat_table_3_1.toml"), [f"ocp.nodes={nodes}"])
problem = build_ocp(scenario)
build = time.perf_counter() - tic
tic2 = time.perf_counter()
sol, _ = solve_problem(problem, starts=1)
solve = time.perf_counter() - tic2
print(json.dumps({"peer": "apf-ocp", "nodes": nodes, "t_f": sol.t_f, "success": sol.success,
                  "build_s": build, "solve_s": solve, "total_s": time.perf_counter() - tic}))
