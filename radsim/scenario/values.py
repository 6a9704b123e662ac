"""Values of a scenario spec: numbers, random draws and small expressions, drawn in a fixed order.

A number-valued key of ``[scenario]`` takes any of::

    duration = 20.0                           # a number
    start_m = [12, 70]                        # a range: a uniform draw (an integer key: inclusive)
    lane = {choice = [0, 1]}                  # one of these, equally likely
    start_m = "ego_start + uniform(12, 70)"   # an expression (Python syntax, a small safe subset)

Expressions read named values (``[scenario.values]``, the street's cross-section, the stage's own
names), constants (``pi``, ``kmh`` = 1 / 3.6: km/h in m/s) and functions: the draws
``uniform(a, b)``, ``integer(a, b)`` (inclusive), ``choice(a, b, ...)``, ``chance(p)`` (True with
probability p), ``normal(mean, sd)``; ``min max abs round floor ceil sqrt sin cos tan atan2
radians degrees sign int float``; ``lane_center(i)`` and ``at_x(road, s)`` / ``at_y(road, s)``
(where a road's centreline is at station ``s``). They are evaluated exactly as Python evaluates
them (left to right, ``a if c else b`` evaluates one branch only), with Python's float
arithmetic, so a preset written as a spec draws the same numbers as the code it replaced.

Every draw comes from the scene's own stream in the order the builder evaluates the keys
(``radsim.scenario.builder`` documents the order); a range or a choice is one draw.
"""
from __future__ import annotations

import ast
import math
from decimal import Decimal

import numpy as np

from ..config import ConfigError

KMH = 1.0 / 3.6  # m/s per km/h (the presets' own constant: speeds in km/h are drawn, then multiplied)

CONSTANTS = {"pi": math.pi, "kmh": KMH, "true": True, "false": False}

#: functions that draw from the scene's stream (each call is one draw, in evaluation order)
DRAWS = ("uniform", "integer", "choice", "chance", "normal")

_PURE = {
    "min": min, "max": max, "abs": abs, "round": round, "int": int, "float": float,
    "floor": math.floor, "ceil": math.ceil, "sqrt": math.sqrt, "sin": math.sin, "cos": math.cos,
    "tan": math.tan, "atan2": math.atan2, "radians": math.radians, "degrees": math.degrees,
    "sign": lambda x: float(np.sign(x)),
}
FUNCTIONS = tuple(_PURE) + DRAWS + ("lane_center", "at_x", "at_y")

_BINARY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.FloorDiv: lambda a, b: a // b, ast.Mod: lambda a, b: a % b,
           ast.Pow: lambda a, b: a ** b}
_COMPARE = {ast.Lt: lambda a, b: a < b, ast.LtE: lambda a, b: a <= b, ast.Gt: lambda a, b: a > b,
            ast.GtE: lambda a, b: a >= b, ast.Eq: lambda a, b: a == b, ast.NotEq: lambda a, b: a != b}


def _python(x):
    """numpy scalars as Python ones (the same value)."""
    return x.item() if isinstance(x, np.generic) else x


class Context:
    """What expressions can read while a scenario is built: the stream, the names and the roads."""

    def __init__(self, rng: np.random.Generator | None, names: dict | None = None, layout=None,
                 routes: dict | None = None):
        self.rng = rng
        self.names = dict(names or {})
        self.layout = layout
        self.routes = routes if routes is not None else {}

    def child(self, **names) -> "Context":
        """The same stream and roads with more names (an actor's own parameters)."""
        ctx = Context(self.rng, {**self.names, **names}, self.layout, self.routes)
        return ctx

    # --- the functions --------------------------------------------------------------------
    def call(self, name: str, args: list, key: str, text: str):
        if name in _PURE:
            return _PURE[name](*args)
        if name in DRAWS:
            if self.rng is None:
                raise ConfigError(key, f"{text!r} draws a random number where none may be drawn")
            rng = self.rng
            if name == "uniform":
                return float(rng.uniform(*args))
            if name == "integer":
                lo, hi = args
                return int(rng.integers(int(lo), int(hi) + 1))
            if name == "choice":
                if not args:
                    raise ConfigError(key, f"choice() in {text!r} needs at least one value")
                return _python(rng.choice(list(args)))
            if name == "chance":
                return bool(rng.random() < args[0])
            return float(rng.normal(*args))
        if name == "lane_center":
            if self.layout is None:
                raise ConfigError(key, f"lane_center() in {text!r}: no street cross-section here")
            return self.layout.lane_center(int(args[0]))
        if name in ("at_x", "at_y"):
            road, s = args
            if road not in self.routes:
                known = ", ".join(self.routes) or "none yet"
                raise ConfigError(key, f"{name}({road!r}, ...) in {text!r}: no such road built before this "
                                       f"key (built: {known})")
            p, _, _, _ = self.routes[road].evaluate(np.array([s], dtype=np.float64))
            return float(p[0, 0 if name == "at_x" else 1])
        raise ConfigError(key, f"unknown function {name}() in {text!r}")


# --- expressions ------------------------------------------------------------------------------
_PARSED: dict[str, ast.Expression] = {}  # expressions are evaluated per actor and per try: parse each once


def parse(text: str, key: str) -> ast.Expression:
    """The syntax tree of an expression, or ConfigError naming ``key`` (only the safe subset)."""
    tree = _PARSED.get(text)
    if tree is None:
        tree = _parse(text, key)
        if len(_PARSED) < 10_000:
            _PARSED[text] = tree
    return tree


def _parse(text: str, key: str) -> ast.Expression:
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as e:
        raise ConfigError(key, f"not an expression: {text!r} ({e.msg})") from None
    for node in ast.walk(tree):
        ok = isinstance(node, (ast.Expression, ast.BinOp, ast.UnaryOp, ast.BoolOp, ast.Compare, ast.IfExp,
                               ast.Call, ast.Name, ast.Constant, ast.Load, ast.operator, ast.unaryop,
                               ast.boolop, ast.cmpop))
        if isinstance(node, ast.operator) and type(node) not in _BINARY:
            ok = False
        if isinstance(node, ast.cmpop) and type(node) not in _COMPARE:
            ok = False
        if isinstance(node, ast.unaryop) and not isinstance(node, (ast.USub, ast.UAdd, ast.Not)):
            ok = False
        if isinstance(node, ast.Call) and (not isinstance(node.func, ast.Name) or node.keywords
                                           or node.func.id not in FUNCTIONS):
            name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise ConfigError(key, f"{text!r}: {name}() is not a function here; use {', '.join(FUNCTIONS)} "
                                   "(positional arguments)")
        if isinstance(node, ast.Constant) and not isinstance(node.value, (int, float, str, bool)):
            ok = False
        if not ok:
            raise ConfigError(key, f"{text!r}: {type(node).__name__} is not allowed in an expression "
                                   "(numbers, names, arithmetic, comparisons, and/or/not, a if c else b, calls)")
    return tree


def names_in(text: str, key: str) -> set[str]:
    """The names an expression reads (functions excluded)."""
    tree = parse(text, key)
    calls = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and id(n) not in calls}


def draws_in(text: str, key: str) -> bool:
    tree = parse(text, key)
    return any(isinstance(n, ast.Call) and n.func.id in DRAWS for n in ast.walk(tree))


def evaluate_expression(text: str, ctx: Context, key: str):
    tree = parse(text, key)

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            if node.id in ctx.names:
                return ctx.names[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            raise ConfigError(key, unknown_name(node.id, text, set(ctx.names) | set(CONSTANTS)))
        if isinstance(node, ast.UnaryOp):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else (+v if isinstance(node.op, ast.UAdd) else not v)
        if isinstance(node, ast.BinOp):
            a = ev(node.left)
            b = ev(node.right)
            return _BINARY[type(node.op)](a, b)
        if isinstance(node, ast.BoolOp):
            v = ev(node.values[0])
            for nxt in node.values[1:]:
                if isinstance(node.op, ast.And) and not v or isinstance(node.op, ast.Or) and v:
                    return v
                v = ev(nxt)
            return v
        if isinstance(node, ast.Compare):
            left = ev(node.left)
            for op, right_node in zip(node.ops, node.comparators):
                right = ev(right_node)
                if not _COMPARE[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.IfExp):
            return ev(node.body) if ev(node.test) else ev(node.orelse)
        if isinstance(node, ast.Call):
            return ctx.call(node.func.id, [ev(a) for a in node.args], key, text)
        raise ConfigError(key, f"cannot evaluate {ast.unparse(node)!r}")  # parse() refuses these

    try:
        return _python(ev(tree))
    except ConfigError:
        raise
    except (TypeError, ValueError, ZeroDivisionError, OverflowError) as e:
        raise ConfigError(key, f"{text!r}: {e}") from None


# --- values -----------------------------------------------------------------------------------
def is_range(value) -> bool:
    return isinstance(value, (list, tuple)) and len(value) == 2 and not any(isinstance(v, (list, dict)) for v in value)


def is_choice(value) -> bool:
    return isinstance(value, dict) and set(value) == {"choice"} and isinstance(value["choice"], (list, tuple))


def evaluate(value, ctx: Context, key: str, integer: bool = False):
    """A spec value: a number (or bool or string), a range (one uniform draw, ``integer``: an
    inclusive integer draw), ``{choice = [...]}`` (one draw) or an expression string."""
    if isinstance(value, str):
        return evaluate_expression(value, ctx, key)
    if is_range(value):
        lo, hi = (evaluate(v, ctx, key) for v in value)
        if ctx.rng is None:
            raise ConfigError(key, f"the range {list(value)!r} is a random draw, not allowed here")
        if integer:
            return int(ctx.rng.integers(int(lo), int(hi) + 1))
        return float(ctx.rng.uniform(lo, hi))
    if is_choice(value):
        options = [evaluate(v, ctx, key) for v in value["choice"]]
        return ctx.call("choice", options, key, repr(value))
    if isinstance(value, np.generic):
        return value.item()
    return value


def random_in(value, key: str) -> bool:
    """Whether evaluating ``value`` draws from the stream (a range, a choice, a draw function)."""
    if isinstance(value, str):
        return draws_in(value, key)
    return is_range(value) or is_choice(value)


def check(value, key: str, names: set[str] | None = None, kinds=(int, float)) -> list[ConfigError]:
    """Static problems of a value (no stream, no build): syntax, unknown names, wrong constants."""
    errors = []
    if isinstance(value, str):
        try:
            unknown = names_in(value, key) - set(CONSTANTS) - (names if names is not None else set())
            if names is not None and unknown:
                errors.append(ConfigError(key, unknown_name(sorted(unknown)[0], value, names | set(CONSTANTS))))
        except ConfigError as e:
            errors.append(e)
    elif is_range(value) or is_choice(value):
        parts = list(value) if is_range(value) else list(value["choice"])
        for v in parts:
            errors += check(v, key, names, kinds)
        if is_choice(value) and not parts:
            errors.append(ConfigError(key, "choice needs at least one value"))
        if is_range(value) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in parts) \
                and parts[0] > parts[1]:
            errors.append(ConfigError(key, f"a range [low, high] needs low <= high, got {list(value)!r}"))
    elif isinstance(value, bool) and bool not in kinds:
        errors.append(ConfigError(key, f"must be a number, a range [low, high], {{choice = [...]}} or an "
                                       f"expression, got {value!r}"))
    elif not isinstance(value, kinds):
        errors.append(ConfigError(key, f"must be a number, a range [low, high], {{choice = [...]}} or an "
                                       f"expression, got {type(value).__name__} {value!r}"))
    return errors


def unknown_name(name: str, text: str, known: set[str]) -> str:
    """The problem of an expression reading a name nothing defines (with the nearest names)."""
    import difflib

    near = difflib.get_close_matches(name, sorted(known), n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(n) for n in near)}?" if near else ""
    return (f"unknown name {name!r} in {text!r}{hint} (a value is a number, a range [low, high], {{choice = [...]}} "
            "or an expression of the names docs/specs.md lists)")


def decimal_sum(values) -> list[float]:
    """Cumulative sums as a person adds decimals (0.45 + 0.2 = 0.65 exactly, as written)."""
    total, out = Decimal(0), []
    for v in values:
        total += Decimal(repr(float(v)))
        out.append(float(total))
    return out


__all__ = ["CONSTANTS", "Context", "DRAWS", "FUNCTIONS", "KMH", "check", "evaluate", "evaluate_expression",
           "is_choice", "is_range", "names_in", "random_in"]
