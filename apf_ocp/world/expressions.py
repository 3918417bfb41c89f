"""Safe arithmetic expression strings -> CasADi expressions, without ``eval``.

A scenario file may give a current field as text, e.g. ``u = "0.5*y*(1 - y)"``.
The text is parsed with :mod:`ast` and only a whitelist of nodes is turned into
CasADi operations: numbers, the names of the given variables, the constants
``pi`` and ``e``, ``+ - * / **``, unary minus, and the functions below.
Anything else (attributes, subscripts, calls of other names, comparisons,
lambdas, ...) is rejected with :class:`ScenarioError`, in words a user knows
(``'^' is not allowed; use ** for powers``), never with a syntax-tree node name.
"""
from __future__ import annotations

import ast
import math

import casadi as ca

from ..errors import ScenarioError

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
#: how much of an expression an error message quotes
SHOWN = 40
OVERFLOW = "the number overflows (a float goes up to about 1.8e308)"
ALLOWED = "use numbers, the variables, + - * / ** and the listed functions"

# Operators outside the whitelist, in the user's words.
_OPERATORS = {
    ast.BitXor: "'^' is not allowed; use ** for powers",
    ast.Mod: "'%' (remainder) is not allowed",
    ast.FloorDiv: "'//' (floor division) is not allowed; use /",
    ast.MatMult: "'@' (matrix product) is not allowed; use *",
    ast.LShift: "'<<' is not allowed",
    ast.RShift: "'>>' is not allowed",
    ast.BitOr: "'|' is not allowed",
    ast.BitAnd: "'&' is not allowed",
    ast.Not: "'not' is not allowed",
    ast.Invert: "'~' is not allowed",
}
# Other syntax, in words (checked in order with isinstance).
_SYNTAX = (
    (ast.Compare, "comparisons are not allowed (<, >, ==, ...); use min() or max()"),
    (ast.BoolOp, "'and' / 'or' are not allowed"),
    (ast.IfExp, "conditional expressions are not allowed (... if ... else ...); use min() or max()"),
    (ast.Attribute, "attribute access is not allowed (a.b); write sin(x), not np.sin(x) or math.sin(x)"),
    (ast.Subscript, "indexing is not allowed (a[...])"),
    (ast.Lambda, "lambda functions are not allowed"),
    (ast.NamedExpr, "assignments (:=) are not allowed"),
    ((ast.ListComp, ast.SetComp, ast.DictComp, ast.GeneratorExp), "comprehensions are not allowed"),
    ((ast.List, ast.Tuple, ast.Set, ast.Dict), "lists, tuples, sets and dicts are not allowed; "
                                               "an expression gives one number"),
    ((ast.JoinedStr, ast.FormattedValue), "f-strings are not allowed"),
    (ast.Starred, "'*' unpacking is not allowed"),
    ((ast.Await, ast.Yield, ast.YieldFrom), "this syntax is not allowed"),
)


def shorten(text: str, limit: int = SHOWN) -> str:
    """``text`` quoted for a message, cut to its first ``limit`` characters + "..."."""
    text = str(text)
    return repr(text) if len(text) <= limit else repr(text[:limit] + "...")


def _constant_problem(value) -> str:
    if isinstance(value, str):
        return "strings are not allowed; write the expression itself (TOML: u = \"0.5*y\")"
    if isinstance(value, bytes):
        return "byte strings are not allowed"
    if isinstance(value, bool) or value is None:
        return "True, False and None are not allowed; use numbers"
    if isinstance(value, complex):
        return "complex numbers (1j) are not allowed"
    if value is Ellipsis:
        return "'...' is not allowed"
    return "this constant is not allowed"


def describe(node) -> str:
    """What is wrong with a node outside the whitelist, in words."""
    if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)]
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)]
    if isinstance(node, ast.Constant):
        return _constant_problem(node.value)
    if isinstance(node, ast.Call):
        if node.keywords:
            return "keyword arguments are not allowed (f(a=1)); pass the arguments in order"
        if isinstance(node.func, ast.Attribute):
            return describe(node.func)
        return "only the listed functions can be called, by name: sin(x), not (...)(x)"
    for kinds, problem in _SYNTAX:
        if isinstance(node, kinds):
            return problem
    return f"this syntax is not allowed; {ALLOWED}"


def _allowed_names(variables) -> str:
    return (f"variables: {', '.join(sorted(variables))}; constants: {', '.join(sorted(CONSTANTS))}; "
            f"functions: {', '.join(sorted(FUNCTIONS))}")


def _syntax_problem(text: str, exc) -> str:
    if isinstance(exc, (RecursionError, MemoryError)):
        return f"expression {shorten(text)} is nested too deeply"
    if not text.strip():
        return "the expression is empty"
    if "\x00" in text:
        return f"expression {shorten(text)} contains a NUL character"
    stripped = text.strip()
    if "=" in stripped.replace("==", "").replace("<=", "").replace(">=", "").replace("!=", ""):
        return f"cannot parse {shorten(text)}: '=' is not allowed; give only the right-hand side"
    msg = (getattr(exc, "msg", None) or type(exc).__name__).split(". ")[0]
    offset = getattr(exc, "offset", None)
    where = f" at character {offset}" if isinstance(offset, int) and 0 < offset <= len(stripped) else ""
    return f"cannot parse {shorten(text)}: {msg}{where}"


def parse_expression(text: str, variables: dict, key: str = "expression"):
    """Turn ``text`` into a CasADi expression of ``variables`` (name -> symbol).

    Raises :class:`ScenarioError` naming ``key`` for anything outside the whitelist.
    """
    if not isinstance(text, str):
        raise ScenarioError(f"expected an expression string, got {type(text).__name__}", key)
    if len(text) > MAX_LENGTH:
        raise ScenarioError(f"expression {shorten(text)} is longer than {MAX_LENGTH} characters "
                            f"({len(text)})", key)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        raise ScenarioError(_syntax_problem(text, exc), key) from None
    shown = shorten(text)

    def fail(problem):
        """The error, quoting the (shortened) text where ``{text}`` is, else at the end."""
        text_ = problem.replace("{text}", shown) if "{text}" in problem else f"{problem} (in {shown})"
        return ScenarioError(text_, key)

    def _real(value):
        if isinstance(value, complex):
            raise fail("the value has a complex (non-real) part")
        return value

    def build(node, depth=0):
        if depth > MAX_DEPTH:
            raise ScenarioError(f"expression {shown} is nested deeper than {MAX_DEPTH} levels", key)
        build_ = lambda child: build(child, depth + 1)  # noqa: E731
        if isinstance(node, ast.Expression):
            return build_(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            try:
                return float(node.value)
            except OverflowError:
                raise fail(OVERFLOW) from None
        if isinstance(node, ast.Name):
            if node.id in variables:
                return variables[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            if node.id in FUNCTIONS:
                raise fail(f"{node.id} is a function; call it, e.g. {node.id}(x)")
            raise fail(f"unknown name {node.id!r} in {{text}}; allowed {_allowed_names(variables)}")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _real(_BINARY[type(node.op)](build_(node.left), build_(node.right)))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = build_(node.operand)
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            name = node.func.id
            if name not in FUNCTIONS:
                raise fail(f"unknown function {name!r} in {{text}}; allowed functions: "
                           f"{', '.join(sorted(FUNCTIONS))}")
            args = [build_(a) for a in node.args]
            if len(args) != ARITY.get(name, 1):
                raise fail(f"{name}() takes {ARITY.get(name, 1)} argument(s), got {len(args)}")
            value = FUNCTIONS[name](*args)
            if value is NotImplemented:
                raise fail(f"cannot evaluate {name}()")
            return _real(value)
        raise fail(describe(node))

    try:
        result = build(tree)
    except ScenarioError:
        raise
    except OverflowError:  # constant folding: 10**10**10, 10**400
        raise fail(OVERFLOW) from None
    except ZeroDivisionError:
        raise fail("division by zero") from None
    except (ArithmeticError, ValueError, TypeError, NotImplementedError) as exc:  # (-8)**0.5, ...
        raise fail(f"cannot evaluate it: {exc}") from None
    if isinstance(result, complex):
        raise fail("the value has a complex (non-real) part")
    if isinstance(result, float) and math.isinf(result):
        raise fail("the value is infinite: the number overflows (or is, e.g., log(0))")
    if isinstance(result, float) and not math.isfinite(result):
        raise fail("the value is not a number (NaN)")
    return ca.SX(result) if isinstance(result, float) else result
