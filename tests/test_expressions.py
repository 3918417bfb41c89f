"""The safe expression parser: correct arithmetic, and nothing but ScenarioError on bad text."""
from __future__ import annotations

import math

import casadi as ca
import pytest
from hypothesis import assume, given, settings, strategies as st

from apf_ocp import ScenarioError
from apf_ocp.world.expressions import parse_expression

X, Y = ca.SX.sym("x"), ca.SX.sym("y")
VARS = {"x": X, "y": Y}


def evaluate(text, x=0.0, y=0.0):
    expr = parse_expression(text, VARS, "stream.u")
    return float(ca.Function("f", [X, Y], [expr])(x, y))


@pytest.mark.parametrize("text,x,y,expected", [
    ("0.5*y*(1 - y)", 0.0, 0.25, 0.5 * 0.25 * 0.75),
    ("1 + 2*3 - 4/8", 0, 0, 6.5),
    ("2**3**2", 0, 0, 2.0 ** 9),             # right associative, as Python
    ("-x**2", 3.0, 0, -9.0),                 # unary minus binds looser than **
    ("(-x)**2", 3.0, 0, 9.0),
    ("+x - -y", 1.5, 2.0, 3.5),
    ("x/y/2", 8.0, 2.0, 2.0),
    ("sin(pi/2) + cos(0) + exp(1) - e", 0, 0, 2.0),
    ("sqrt(x) + abs(y) + fabs(-1)", 4.0, -3.0, 6.0),
    ("atan2(y, x)", -1.0, 1.0, 3 * math.pi / 4),
    ("hypot(x, y)", 3.0, 4.0, 5.0),
    ("min(x, y) + max(x, y)", 1.0, 7.0, 8.0),
    ("log(e**2) + tanh(0) + sinh(0) + cosh(0)", 0, 0, 3.0),
    ("asin(1) + acos(1) + atan(1) + tan(0)", 0, 0, math.pi / 2 + math.pi / 4),
    ("  4*2.5e-1*x  ", 2.0, 0, 2.0),
    ("7", 0, 0, 7.0),
])
def test_valid_arithmetic(text, x, y, expected):
    assert evaluate(text, x, y) == pytest.approx(expected, rel=1e-14, abs=1e-14)


def test_constant_expression_is_casadi():
    assert isinstance(parse_expression("2.5", VARS), ca.SX)
    assert float(parse_expression("2.5", VARS)) == 2.5


@pytest.mark.parametrize("text", [
    "__import__('os')",
    "__import__('os').system('echo hi')",
    "x.__class__",
    "(1).real",
    "x.real",
    "lambda: 1",
    "lambda x: x",
    "os",
    "open('/etc/passwd')",
    "eval('1')",
    "exec('1')",
    "globals()",
    "q + 1",
    "x[0]",
    "[x for x in (1, 2)]",
    "(z := 1)",
    "x if y else 1",
    "x < y",
    "x and y",
    "not x",
    "~x",
    "x % 2",
    "x // 2",
    "x @ y",
    "x << 1",
    "sin(x=1)",
    "'text'",
    "b'bytes'",
    "None",
    "True",
    "1j",
    "...",
    "[1, 2]",
    "{1: 2}",
    "(1, 2)",
    "f'{x}'",
    "sin",
    "sin(x)(y)",
    "",
    "   ",
    "1 +",
    "x y",
    "import os",
    "x = 1",
    "\x00",
    "1" * 2001,
], ids=lambda t: repr(t)[:40])
def test_rejected(text):
    with pytest.raises(ScenarioError) as info:
        parse_expression(text, VARS, "stream.u")
    assert info.value.key == "stream.u"


def test_non_string_rejected():
    for value in (1.0, None, ["x"], b"x"):
        with pytest.raises(ScenarioError):
            parse_expression(value, VARS, "stream.v")


def test_unknown_name_lists_allowed_names():
    with pytest.raises(ScenarioError, match="unknown name 'z'.*x, y"):
        parse_expression("z*2", VARS, "stream.u")


# ------------------------------------------------------------------ constant arithmetic edge cases
# Text that is well formed but whose constant folding is undefined must give a
# ScenarioError or a CasADi expression (IEEE inf/nan), never a Python exception.

def _scenario_error_or_casadi(text):
    try:
        out = parse_expression(text, VARS, "stream.u")
    except ScenarioError:
        return
    assert isinstance(out, (ca.SX, ca.MX, ca.DM)), type(out)


UNDEFINED = ["1/0", "x/0", "0**-1", "10**400", "1e308*10", "(-8)**0.5", "log(0)", "sqrt(-1)",
             "sin((-8)**0.5)", "abs((-8)**0.5)", "atan2((-8)**0.5, 1)", "min((-8)**0.5, x)",
             "hypot((-8)**0.5, 1)", "(-8)**0.5 + x", "exp(1000)*0 + x"]


@pytest.mark.parametrize("text", UNDEFINED + ["1" + "0" * 400], ids=UNDEFINED + ["400-digit-int"])
def test_undefined_constant_arithmetic(text):
    _scenario_error_or_casadi(text)


@pytest.mark.parametrize("text", ["sin(1, 2)", "sin()", "atan2(1)", "atan2(x)", "min(1)", "max(1, 2, 3)",
                                  "hypot(x)"])
def test_wrong_number_of_arguments(text):
    with pytest.raises(ScenarioError, match="argument"):
        parse_expression(text, VARS, "stream.u")


@pytest.mark.parametrize("text", ["-" * 1500 + "x", "(" * 150 + "x" + ")" * 150, "+".join(["x"] * 900)],
                         ids=["1500-unary-minus", "150-parentheses", "900-term-sum"])
def test_deeply_nested(text):
    _scenario_error_or_casadi(text)


# ------------------------------------------------------------------ property: random expression trees

@st.composite
def expr_tree(draw, depth=0):
    """(text, value at x = 0.7, y = -1.3) built in parallel."""
    x, y = 0.7, -1.3
    if depth >= 4 or draw(st.integers(0, 3)) == 0:
        leaf = draw(st.sampled_from(["x", "y", "pi", "e", "num"]))
        if leaf == "num":
            v = draw(st.floats(0.0, 10.0, allow_nan=False).map(lambda f: round(f, 3)))
            return repr(v), v
        return leaf, {"x": x, "y": y, "pi": math.pi, "e": math.e}[leaf]
    kind = draw(st.sampled_from(["+", "-", "*", "/", "neg", "sin", "cos", "tanh", "atan", "exp", "hypot",
                                 "min", "max", "atan2", "sq"]))
    a_text, a = draw(expr_tree(depth + 1))
    if kind in ("neg", "sin", "cos", "tanh", "atan", "exp", "sq"):
        if kind == "neg":
            return f"-({a_text})", -a
        if kind == "sq":
            return f"({a_text})**2", a * a
        if kind == "exp":
            assume(abs(a) < 50)
            return f"exp({a_text})", math.exp(a)
        return f"{kind}({a_text})", getattr(math, kind)(a)
    b_text, b = draw(expr_tree(depth + 1))
    if kind == "/":
        assume(abs(b) > 1e-3)
        return f"({a_text})/({b_text})", a / b
    if kind in "+-*":
        return f"({a_text}){kind}({b_text})", {"+": a + b, "-": a - b, "*": a * b}[kind]
    fn = {"hypot": math.hypot, "min": min, "max": max, "atan2": math.atan2}[kind]
    return f"{kind}({a_text}, {b_text})", fn(a, b)


@settings(max_examples=100)
@given(tree=expr_tree())
def test_random_expression_trees_evaluate_like_python(tree):
    text, expected = tree
    assume(math.isfinite(expected) and abs(expected) < 1e12)
    assert evaluate(text, 0.7, -1.3) == pytest.approx(expected, rel=1e-9, abs=1e-9)


TOKENS = ["x", "y", "0", "1", "2.5", "400", "1e308", "pi", "e", "(", ")", "+", "-", "*", "/", "**", ",",
          ".", "sin", "atan2", "min", "exp", "log", "sqrt", "[", "]", "lambda", ":", "__import__", "'os'",
          " ", "if", "else", "=", "j", "_", "\\", "\n", "#"]


@settings(max_examples=100)
@given(tokens=st.lists(st.sampled_from(TOKENS), max_size=12))
def test_random_token_soup_only_raises_scenario_error(tokens):
    _scenario_error_or_casadi("".join(tokens))


@settings(max_examples=100)
@given(text=st.text(max_size=40))
def test_random_text_only_raises_scenario_error(text):
    _scenario_error_or_casadi(text)


FUNCTION_NAMES = ["sin", "cos", "exp", "log", "sqrt", "atan2", "hypot", "min", "max", "abs", "tanh"]
hostile = st.recursive(
    st.sampled_from(["x", "y", "0", "1", "-8", "0.5", "400", "1e308", "pi"]),
    lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "**"]), inner).map(lambda t: f"({t[0]}){t[1]}({t[2]})"),
        inner.map(lambda a: f"-({a})"),
        st.tuples(st.sampled_from(FUNCTION_NAMES), st.lists(inner, max_size=3)).map(
            lambda t: f"{t[0]}({', '.join(t[1])})")),
    max_leaves=6)


@settings(max_examples=100)
@given(text=hostile)
def test_random_well_formed_expressions_only_raise_scenario_error(text):
    """Syntactically valid text over the allowed names, constants and functions, with any
    number of arguments: a ScenarioError or a CasADi expression, nothing else."""
    _scenario_error_or_casadi(text)
