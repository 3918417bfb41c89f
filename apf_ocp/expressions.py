"""Safe arithmetic expression strings -> CasADi expressions, without ``eval``.

A scenario file may give a current field as text, e.g. ``u = "0.5*y*(1 - y)"``.
The text is parsed with :mod:`ast` and only a whitelist of nodes is turned into
CasADi operations: numbers, the names of the given variables, the constants
``pi`` and ``e``, ``+ - * / **``, unary minus, and the functions below.
Anything else (attributes, subscripts, calls of other names, comparisons,
lambdas, ...) is rejected with :class:`ScenarioError`.
"""
from __future__ import annotations

import ast
import math

import casadi as ca

from .errors import ScenarioError

FUNCTIONS = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan,
    "asin": ca.asin, "acos": ca.acos, "atan": ca.atan, "atan2": ca.atan2,
    "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh,
    "exp": ca.exp, "log": ca.log, "sqrt": ca.sqrt, "abs": ca.fabs,
    "fabs": ca.fabs, "hypot": lambda a, b: ca.sqrt(a * a + b * b),
    "min": ca.fmin, "max": ca.fmax,
}
CONSTANTS = {"pi": math.pi, "e": math.e}
_BINARY = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a ** b,
}
MAX_LENGTH = 2000


def parse_expression(text: str, variables: dict, key: str = "expression"):
    """Turn ``text`` into a CasADi expression of ``variables`` (name -> symbol).

    Raises :class:`ScenarioError` naming ``key`` for anything outside the whitelist.
    """
    if not isinstance(text, str):
        raise ScenarioError(f"expected an expression string, got {type(text).__name__}", key)
    if len(text) > MAX_LENGTH:
        raise ScenarioError(f"expression longer than {MAX_LENGTH} characters", key)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ScenarioError(f"cannot parse expression {text!r}: {exc.msg}", key) from None

    def build(node):
        if isinstance(node, ast.Expression):
            return build(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id in variables:
                return variables[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            allowed = ", ".join(sorted(variables) + sorted(CONSTANTS))
            raise ScenarioError(f"unknown name {node.id!r} in {text!r} (allowed: {allowed})", key)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _BINARY[type(node.op)](build(node.left), build(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = build(node.operand)
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            name = node.func.id
            if name not in FUNCTIONS:
                raise ScenarioError(
                    f"function {name!r} is not allowed in {text!r} "
                    f"(allowed: {', '.join(sorted(FUNCTIONS))})", key)
            args = [build(a) for a in node.args]
            try:
                return FUNCTIONS[name](*args)
            except TypeError:
                raise ScenarioError(f"wrong number of arguments to {name}() in {text!r}", key) from None
        raise ScenarioError(
            f"{type(node).__name__} is not allowed in expression {text!r}; "
            "use numbers, variables, + - * / ** and math functions", key)

    result = build(tree)
    return ca.SX(result) if isinstance(result, float) else result
