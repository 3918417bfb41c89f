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
ARITY = {"atan2": 2, "hypot": 2, "min": 2, "max": 2}
CONSTANTS = {"pi": math.pi, "e": math.e}
MAX_DEPTH = 100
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
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        msg = getattr(exc, "msg", None) or type(exc).__name__
        raise ScenarioError(f"cannot parse expression {text!r}: {msg}", key) from None

    def _real(value):
        if isinstance(value, complex):
            raise ScenarioError(f"{text!r} has a complex (non-real) part", key)
        return value

    def build(node, depth=0):
        if depth > MAX_DEPTH:
            raise ScenarioError(f"expression nested deeper than {MAX_DEPTH} levels", key)
        build_ = lambda child: build(child, depth + 1)  # noqa: E731
        if isinstance(node, ast.Expression):
            return build_(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            try:
                value = float(node.value)
            except OverflowError:
                raise ScenarioError(f"number too large in {text!r}", key) from None
            return value
        if isinstance(node, ast.Name):
            if node.id in variables:
                return variables[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            allowed = ", ".join(sorted(variables) + sorted(CONSTANTS))
            raise ScenarioError(f"unknown name {node.id!r} in {text!r} (allowed: {allowed})", key)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _real(_BINARY[type(node.op)](build_(node.left), build_(node.right)))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = build_(node.operand)
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            name = node.func.id
            if name not in FUNCTIONS:
                raise ScenarioError(
                    f"function {name!r} is not allowed in {text!r} "
                    f"(allowed: {', '.join(sorted(FUNCTIONS))})", key)
            args = [build_(a) for a in node.args]
            if len(args) != ARITY.get(name, 1):
                raise ScenarioError(f"{name}() takes {ARITY.get(name, 1)} argument(s), got {len(args)} "
                                    f"in {text!r}", key)
            value = FUNCTIONS[name](*args)
            if value is NotImplemented:
                raise ScenarioError(f"cannot evaluate {name}() in {text!r}", key)
            return _real(value)
        raise ScenarioError(
            f"{type(node).__name__} is not allowed in expression {text!r}; "
            "use numbers, variables, + - * / ** and math functions", key)

    try:
        result = build(tree)
    except (ArithmeticError, ValueError, TypeError, NotImplementedError) as exc:  # constant folding: 1/0, 10**400, (-8)**0.5
        raise ScenarioError(f"cannot evaluate {text!r}: {exc}", key) from None
    if isinstance(result, complex) or (isinstance(result, float) and not math.isfinite(result)):
        raise ScenarioError(f"{text!r} is not a finite real number", key)
    return ca.SX(result) if isinstance(result, float) else result
