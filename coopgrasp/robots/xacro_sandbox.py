"""Xacro expanded without Python: a restricted evaluator for `${...}` and `$(...)`.

The `xacro` package evaluates `${...}` with Python's `eval` (its `safe_eval` blocks dunder
*names* only, so `python.vars`, `python.type` and string keys reach any function's globals),
`$(eval ...)` with a bare `eval`, and `$(env ...)`, `$(optenv ...)`, `load_yaml` and
`<xacro:include>` read whatever the process can read — all into the URDF that is attached to
the log. Here the package keeps its macro and property machinery, but:

- every `${...}` and `$(eval ...)` is parsed with `ast` and walked by `evaluate`: literals,
  property lookups, arithmetic, comparisons, boolean logic, `x if c else y`, subscripts of
  lists, tuples, dicts and strings, attribute access on xacro namespaces (`math.pi`,
  `xacro.arg`) and on loaded YAML, calls of a fixed table of functions (math, the
  `python.*`/xacro builtins that only compute on values) and of a few string/dict methods;
  anything else (lambda, comprehensions, f-strings, `vars`, `type`, `getattr`, `__x__`) is
  refused by name. Every intermediate result is bounded in size (`MAX_ITEMS`, `MAX_INT_BITS`);
- `$(arg)`, `$(dirname)` and `$(find PKG)` are resolved (find: in the package roots the URDF's
  package:// URIs are searched in); `$(env)`, `$(optenv)` and `$(cwd)` are refused;
- files (the root xacro, `<xacro:include>`, `load_yaml`) are read only below the allowed
  roots: the robot's folder, the xacro's own folder and its parent, robot.yaml's
  package_dirs, and installed description packages (symlinks resolved first).

`expand` runs one expansion with xacro's module functions swapped for these; xacro keeps its
state in module globals, so expansions are serialised by a lock.
"""

from __future__ import annotations

import ast
import builtins
import math
import operator
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: Longest string, list, dict or set one operation may build (items or characters).
MAX_ITEMS = 1_000_000
#: Largest value (items and characters, nested ones counted) an expression may build: str()
#: of a list holding one long list many times would otherwise be unbounded.
MAX_WEIGHT = 8_000_000
#: Largest integer (bits) an expression may build: 10**3000 fits, 2**10**9 does not.
MAX_INT_BITS = 10_000
#: Longest expression text (characters) and most AST nodes in one expression.
MAX_EXPR_CHARS = 10_000
MAX_EXPR_NODES = 2_000
#: Largest file read by `<xacro:include>` or `load_yaml` (bytes).
MAX_FILE_BYTES = 4 * 1024 * 1024

_LOCK = threading.Lock()


class XacroRefused(Exception):
    """A construct the sandbox does not evaluate, or a file or value outside its bounds."""


_DOCS = "a .xacro is code: see docs/robots.md for what its expressions may use"


def _refuse(what: str) -> XacroRefused:
    return XacroRefused(f"{what} ({_DOCS})")


# --- bounds -----------------------------------------------------------------------------------


def _check_int(value: Any) -> Any:
    big = isinstance(value, int) and value.bit_length() > MAX_INT_BITS
    if big and not isinstance(value, bool):
        raise _refuse(f"an integer of more than {MAX_INT_BITS} bits")
    return value


class _Weights:
    """The size of values: 1 for a number, the length of a string, a container's length plus
    its items' weights (shared items counted each time: `str()` writes them each time).
    Memoised by identity (the objects are kept alive, and nothing here mutates them)."""

    def __init__(self) -> None:
        self.memo: dict[int, tuple[Any, int]] = {}

    def of(self, value: Any) -> int:
        if isinstance(value, (str, bytes)):
            return len(value)
        if not isinstance(value, (list, tuple, dict, set, frozenset)):
            _check_int(value)
            return 1
        hit = self.memo.get(id(value))
        if hit is not None and hit[0] is value:
            return hit[1]
        total = len(value)
        items = [*value.keys(), *value.values()] if isinstance(value, dict) else value
        for item in items:
            total += self.of(item)
            if total > MAX_WEIGHT:
                raise _refuse(f"a value of more than {MAX_WEIGHT} items and characters")
        self.memo[id(value)] = (value, total)
        return total

    def bound(self, value: Any) -> Any:
        if self.of(value) > MAX_WEIGHT:
            raise _refuse(f"a value of more than {MAX_WEIGHT} items and characters")
        return value


def _pow(a: Any, b: Any) -> Any:
    ints = isinstance(a, int) and isinstance(b, int) and abs(a) > 1 and b > 0
    # a float result overflows on its own; an integer one grows without bound
    if ints and b * math.log2(abs(a)) > MAX_INT_BITS:
        raise _refuse(f"{a} ** {b} is an integer of more than {MAX_INT_BITS} bits")
    return operator.pow(a, b)


def _mul(a: Any, b: Any) -> Any:
    for seq, n in ((a, b), (b, a)):
        repeated = isinstance(seq, (str, list, tuple)) and isinstance(n, int)
        if repeated and len(seq) * max(n, 0) > MAX_ITEMS:
            raise _refuse(f"a repetition to more than {MAX_ITEMS} items")
    return operator.mul(a, b)


def _lshift(a: Any, b: Any) -> Any:
    if isinstance(b, int) and b > MAX_INT_BITS:
        raise _refuse(f"a shift by more than {MAX_INT_BITS} bits")
    return operator.lshift(a, b)


def _mod(a: Any, b: Any) -> Any:
    if isinstance(a, str):  # %-formatting: widths are bounded like any string
        if not isinstance(b, (tuple, dict)):
            b = (b,)
        if not all(isinstance(v, (int, str, float)) for v in _values(b)):
            raise _refuse("%-formatting of anything but numbers and strings")
        if "*" in a or any(len(w) > 6 for w in _widths(a)):
            raise _refuse("a %-format width of more than 6 digits")
    return operator.mod(a, b)


def _values(b: Any) -> list[Any]:
    return list(b.values()) if isinstance(b, dict) else list(b)


def _widths(fmt: str) -> list[str]:
    import re

    return re.findall(r"%[-+ #0]*(\d+)", fmt)


_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: _mul,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: _mod,
    ast.Pow: _pow,
    ast.LShift: _lshift,
    ast.RShift: operator.rshift,
    ast.BitAnd: operator.and_,
    ast.BitOr: operator.or_,
    ast.BitXor: operator.xor,
}
_UNARY: dict[type, Callable[[Any], Any]] = {
    ast.UAdd: operator.pos,
    ast.USub: operator.neg,
    ast.Not: operator.not_,
    ast.Invert: operator.invert,
}
_COMPARE: dict[type, Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b,
    ast.Is: operator.is_,
    ast.IsNot: operator.is_not,
}

# --- the functions an expression may call ---------------------------------------------------


def _range(*args: int) -> list[int]:
    r = range(*args)
    if len(r) > MAX_ITEMS:
        raise _refuse(f"a range of more than {MAX_ITEMS} items")
    return list(r)


def _factorial(n: int) -> int:
    if n > 1000:
        raise _refuse("factorial of more than 1000")
    return math.factorial(n)


def _listed(f: Callable[..., Any]) -> Callable[..., Any]:
    """An iterator-returning builtin made to return a bounded list."""

    def call(*args: Any) -> list[Any]:
        out = []
        for item in f(*args):
            out.append(item)
            if len(out) > MAX_ITEMS:
                raise _refuse(f"a sequence of more than {MAX_ITEMS} items")
        return out

    return call


def _sum(items: Any, start: Any = 0) -> Any:
    if not isinstance(start, (int, float)):
        raise _refuse("sum() of anything but numbers")
    return sum(items, start)


def _sorted(items: Any, *, reverse: bool = False) -> list[Any]:
    return sorted(items, reverse=reverse)


#: Builtins an expression may call, by the name xacro exposes them under (directly or as
#: python.NAME). `type`, `vars`, `isinstance`, `issubclass`, `hash`, `slice`, `complex` are not
#: here: they are reflection, not arithmetic.
_BUILTINS: dict[str, Callable[..., Any]] = {
    "abs": abs,
    "all": all,
    "any": any,
    "bool": bool,
    "dict": dict,
    "divmod": divmod,
    "enumerate": _listed(enumerate),
    "float": float,
    "frozenset": frozenset,
    "int": int,
    "len": len,
    "list": list,
    "max": max,
    "min": min,
    "ord": ord,
    "range": _range,
    "repr": repr,
    "reversed": _listed(reversed),
    "round": round,
    "set": set,
    "sorted": _sorted,
    "str": str,
    "sum": _sum,
    "tuple": tuple,
    "zip": _listed(zip),
}
_MATH = {
    name: getattr(math, name)  # getattr-ok: a fixed list of math's own functions
    for name in [
        "acos",
        "acosh",
        "asin",
        "asinh",
        "atan",
        "atan2",
        "atanh",
        "cbrt",
        "ceil",
        "comb",
        "copysign",
        "cos",
        "cosh",
        "degrees",
        "dist",
        "erf",
        "erfc",
        "exp",
        "exp2",
        "expm1",
        "fabs",
        "floor",
        "fmod",
        "frexp",
        "fsum",
        "gamma",
        "gcd",
        "hypot",
        "isclose",
        "isfinite",
        "isinf",
        "isnan",
        "isqrt",
        "lcm",
        "ldexp",
        "lgamma",
        "log",
        "log10",
        "log1p",
        "log2",
        "modf",
        "nextafter",
        "perm",
        "pow",
        "prod",
        "radians",
        "remainder",
        "sin",
        "sinh",
        "sqrt",
        "tan",
        "tanh",
        "trunc",
        "ulp",
    ]
    if hasattr(math, name)  # getattr-ok: the math module's own functions, by a fixed list
}
_MATH["factorial"] = _factorial
for _name in ("comb", "perm"):  # huge results in long time: bound their arguments

    def _small(f: Callable[..., int], name: str = _name) -> Callable[..., int]:
        def call(*args: int) -> int:
            if any(isinstance(a, int) and a > 1000 for a in args):
                raise _refuse(f"math.{name} of more than 1000")
            return f(*args)

        return call

    _MATH[_name] = _small(_MATH[_name])

#: Methods of values an expression may call: they compute on the value only (no str.format:
#: its fields reach attributes; no ljust/center/zfill: unbounded widths).
_METHODS: dict[type, frozenset[str]] = {
    str: frozenset(
        [
            "capitalize",
            "casefold",
            "count",
            "endswith",
            "find",
            "index",
            "isalnum",
            "isalpha",
            "isdigit",
            "islower",
            "isnumeric",
            "isspace",
            "isupper",
            "join",
            "lower",
            "lstrip",
            "partition",
            "removeprefix",
            "removesuffix",
            "replace",
            "rfind",
            "rindex",
            "rpartition",
            "rsplit",
            "rstrip",
            "split",
            "splitlines",
            "startswith",
            "strip",
            "swapcase",
            "title",
            "upper",
        ]
    ),
    dict: frozenset(["get", "items", "keys", "values"]),
    list: frozenset(["count", "index"]),
    tuple: frozenset(["count", "index"]),
}


class _Method:
    """A bound method of the `_METHODS` table, result bounded."""

    def __init__(self, f: Callable[..., Any], name: str) -> None:
        self.f, self.name = f, name

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self.name == "replace" and len(args) >= 2 and isinstance(args[1], str):
            text = self.f.__self__  # type: ignore[attr-defined]
            if (len(text) + 1) * len(args[1]) > MAX_ITEMS:
                raise _refuse(f"a replace that may build more than {MAX_ITEMS} characters")
        if self.name == "join" and args:
            parts = list(args[0])
            text = self.f.__self__  # type: ignore[attr-defined]
            size = sum(len(p) for p in parts if isinstance(p, str)) + len(text) * len(parts)
            if size > MAX_ITEMS:
                raise _refuse(f"a join of more than {MAX_ITEMS} characters")
            args = (parts, *args[1:])
        out = self.f(*args, **kwargs)
        if self.name in ("items", "keys", "values"):
            out = list(out)
        return out


# --- the evaluator ----------------------------------------------------------------------------


class Sandbox:
    """What one expansion may call and read: the function table (with xacro's own objects
    mapped to their safe versions) and the roots files are read under."""

    def __init__(self, roots: list[Path], package_dirs: list[Path]) -> None:
        import xacro

        self.roots = [r.resolve() for r in roots]
        self.weights = _Weights()
        self.package_dirs = package_dirs
        self.calls: dict[int, Callable[..., Any]] = {}  # id(xacro's object) -> safe callable
        self.keep: list[Any] = []  # the objects whose ids are keys (kept alive)
        g = xacro._global_symbols
        spaces = [g] + [g[ns] for ns in ("python", "math", "xacro") if ns in g]
        safe_xacro = {
            "arg": lambda name: xacro.substitution_args_context["arg"][name],
            "load_yaml": self.load_yaml,
            "abs_filename": xacro.abs_filename_spec,
            "dotify": xacro.YamlDictWrapper,
            "tokenize": xacro.tokenize,
        }
        for space in spaces:
            for name in list(dict.keys(space)):
                obj = dict.__getitem__(space, name)
                if not callable(obj) or isinstance(obj, type(space)):
                    continue
                safe = _BUILTINS.get(name) or _MATH.get(name) or safe_xacro.get(name)
                if safe is None and name in ("message", "warning", "error", "print_location"):
                    safe = obj  # xacro's printers: text to stderr
                if name == "fatal":
                    safe = obj  # raises XacroException with the text
                if safe is not None:
                    self.calls[id(obj)] = safe
                    self.keep.append(obj)
        for safe in [*_BUILTINS.values(), *_MATH.values()]:
            self.calls[id(safe)] = safe
            self.keep.append(safe)

    # files

    def check_file(self, filename: str, what: str) -> Path:
        """The resolved path of `filename` if it lies below an allowed root and is a regular
        file; XacroRefused otherwise."""
        import stat

        path = Path(filename)
        try:
            real = path.resolve(strict=True)
        except OSError as exc:
            raise XacroRefused(f"{what} {filename}: {exc.strerror or exc}") from None
        except RuntimeError as exc:  # a symlink loop
            raise XacroRefused(f"{what} {filename}: {exc}") from None
        if not any(real.is_relative_to(root) for root in self.roots):
            roots = "\n  ".join(str(r) for r in self.roots)
            raise _refuse(
                f"{what} {filename}: outside the robot's package (files are read only below:"
                f"\n  {roots}\n)"
            )
        if not stat.S_ISREG(real.stat().st_mode):
            raise XacroRefused(f"{what} {filename}: not a regular file")
        if real.stat().st_size > MAX_FILE_BYTES:
            raise XacroRefused(f"{what} {filename}: larger than {MAX_FILE_BYTES} bytes")
        return real

    def load_yaml(self, filename: str) -> Any:
        import xacro
        import yaml

        path = self.check_file(xacro.abs_filename_spec(str(filename)), "load_yaml")
        text = path.read_text(encoding="utf-8")
        xacro.all_includes.append(str(path))
        return xacro.YamlListWrapper.wrap(yaml.safe_load(text))

    def find(self, package: str) -> str:
        """`$(find PKG)`: the package's folder among the package roots."""
        for root in self.package_dirs:
            for candidate in (root / package, root) if root.name == package else (root / package,):
                if candidate.is_dir():
                    return str(candidate.resolve())
        searched = ", ".join(str(d) for d in self.package_dirs) or "(none)"
        raise XacroRefused(f"$(find {package}): the package is in none of: {searched}")

    # expressions

    def evaluate(self, expr: str, symbols: Any) -> Any:
        """The value of one `${...}` expression over xacro's symbol table `symbols`."""
        text = expr.strip()
        if len(text) > MAX_EXPR_CHARS:
            raise _refuse(f"an expression longer than {MAX_EXPR_CHARS} characters")
        try:
            tree = ast.parse(text, "<expression>", mode="eval")
        except SyntaxError as exc:
            raise XacroRefused(f"not an expression: {exc.msg}") from None
        n = sum(1 for _ in ast.walk(tree))
        if n > MAX_EXPR_NODES:
            raise _refuse(f"an expression of more than {MAX_EXPR_NODES} parts")
        return _Walk(self, symbols).eval(tree.body)


class _Walk:
    def __init__(self, box: Sandbox, symbols: Any) -> None:
        self.box, self.symbols = box, symbols

    def eval(self, node: ast.AST) -> Any:
        handler = getattr(self, f"_{type(node).__name__}", None)  # getattr-ok: AST dispatch
        if handler is None:
            raise _refuse(f"{_construct(node)} is not evaluated in a xacro expression")
        return self.box.weights.bound(handler(node))

    def _Constant(self, node: ast.Constant) -> Any:
        if not isinstance(node.value, (int, float, str, bool, type(None))):
            raise _refuse(f"the literal {node.value!r}")
        return node.value

    def _Name(self, node: ast.Name) -> Any:
        if node.id.startswith("__"):
            raise _refuse(f"the name '{node.id}'")
        try:
            return self.symbols[node.id]
        except KeyError:
            raise self._undefined(node.id) from None

    @staticmethod
    def _undefined(name: str) -> Exception:
        if name in dir(builtins):
            return _refuse(f"name '{name}' is not defined: Python's builtins are not available")
        return NameError(f"name '{name}' is not defined")

    def _Attribute(self, node: ast.Attribute) -> Any:
        import xacro

        base = self.eval(node.value)
        attr = node.attr
        if attr.startswith("_"):
            raise _refuse(f"the attribute '.{attr}'")
        if isinstance(base, xacro.NameSpace):  # math.pi, xacro.arg: a table lookup
            try:
                return base[attr]
            except KeyError:
                raise self._undefined(attr) from None
        if isinstance(base, xacro.YamlDictWrapper):  # loaded YAML: a key lookup
            return getattr(base, attr)  # getattr-ok: YamlDictWrapper maps it to its key
        for kind, names in _METHODS.items():
            if isinstance(base, kind) and attr in names:
                return _Method(getattr(base, attr), attr)  # getattr-ok: from the table
        raise _refuse(f"the attribute '.{attr}' of a {type(base).__name__}")

    def _Subscript(self, node: ast.Subscript) -> Any:
        base = self.eval(node.value)
        if not isinstance(base, (str, list, tuple, dict)):
            raise _refuse(f"indexing a {type(base).__name__}")
        if isinstance(node.slice, ast.Slice):
            s = node.slice
            parts = [None if p is None else self.eval(p) for p in (s.lower, s.upper, s.step)]
            if not all(p is None or isinstance(p, int) for p in parts):
                raise XacroRefused("slice bounds must be integers")
            return base[slice(*parts)]
        key = self.eval(node.slice)
        if isinstance(key, str) and key.startswith("__"):
            raise _refuse(f"the key '{key}'")
        return base[key]

    def _Call(self, node: ast.Call) -> Any:
        func = self.eval(node.func)
        safe = func if isinstance(func, _Method) else self.box.calls.get(id(func))
        if safe is None:
            raise _refuse(f"calling {_call_name(node.func)} is not allowed")
        args = []
        for a in node.args:
            if isinstance(a, ast.Starred):
                raise _refuse("*arguments")
            args.append(self.eval(a))
        kwargs = {}
        for k in node.keywords:
            if k.arg is None:
                raise _refuse("**arguments")
            kwargs[k.arg] = self.eval(k.value)
        return safe(*args, **kwargs)

    def _BinOp(self, node: ast.BinOp) -> Any:
        op = _BINOPS.get(type(node.op))
        if op is None:
            raise _refuse(f"the operator {type(node.op).__name__}")
        return op(self.eval(node.left), self.eval(node.right))

    def _UnaryOp(self, node: ast.UnaryOp) -> Any:
        return _UNARY[type(node.op)](self.eval(node.operand))

    def _BoolOp(self, node: ast.BoolOp) -> Any:
        value: Any = None
        for v in node.values:
            value = self.eval(v)
            if isinstance(node.op, ast.And) and not value:
                return value
            if isinstance(node.op, ast.Or) and value:
                return value
        return value

    def _Compare(self, node: ast.Compare) -> Any:
        left = self.eval(node.left)
        for op, comp in zip(node.ops, node.comparators, strict=True):
            right = self.eval(comp)
            if not _COMPARE[type(op)](left, right):
                return False
            left = right
        return True

    def _IfExp(self, node: ast.IfExp) -> Any:
        return self.eval(node.body) if self.eval(node.test) else self.eval(node.orelse)

    def _List(self, node: ast.List) -> Any:
        return [self.eval(e) for e in node.elts]

    def _Tuple(self, node: ast.Tuple) -> Any:
        return tuple(self.eval(e) for e in node.elts)

    def _Set(self, node: ast.Set) -> Any:
        return {self.eval(e) for e in node.elts}

    def _Dict(self, node: ast.Dict) -> Any:
        if any(k is None for k in node.keys):
            raise _refuse("**unpacking in a dict")
        return {self.eval(k): self.eval(v) for k, v in zip(node.keys, node.values, strict=True)}


_CONSTRUCTS = {
    "Lambda": "a lambda",
    "ListComp": "a list comprehension",
    "SetComp": "a set comprehension",
    "DictComp": "a dict comprehension",
    "GeneratorExp": "a generator expression",
    "JoinedStr": "an f-string",
    "NamedExpr": "an assignment (:=)",
    "Await": "await",
    "Yield": "yield",
    "YieldFrom": "yield",
    "Starred": "*unpacking",
}


def _construct(node: ast.AST) -> str:
    kind = type(node).__name__
    return _CONSTRUCTS.get(kind, f"the construct {kind}")


def _call_name(node: ast.AST) -> str:
    try:
        return f"'{ast.unparse(node)}'"
    except Exception:  # pragma: no cover - unparse handles every expression node
        return "this function"


# --- substitution args: $(...) ------------------------------------------------------------------


def _extension(box: Sandbox, text: str) -> str:
    """One `$(command args)` (already free of nested expressions)."""
    import xacro
    from xacro.substitution_args import convert_value

    body = text[2:-1].strip()
    command, _, rest = body.partition(" ")
    rest = rest.strip()
    if command == "arg":
        try:
            return xacro.substitution_args_context["arg"][rest]
        except KeyError:
            raise XacroRefused(
                f'$(arg {rest}): undefined argument (declare <xacro:arg name="{rest}"/> or '
                "give it in robot.yaml's xacro_args)"
            ) from None
    if command == "dirname":
        # as xacro: the folder of the file being expanded (the root one, not an include)
        return os.path.dirname(os.path.abspath(xacro.filestack[0] or "."))
    if command == "find":
        return box.find(rest)
    if command == "eval":
        args = xacro.substitution_args_context.get("arg", {})
        table = xacro.Table(xacro._global_symbols)
        for k, v in args.items():
            table[k] = convert_value(v, "auto")
        return str(box.evaluate(rest, table))
    if command in ("env", "optenv", "cwd"):
        raise _refuse(
            f"$({body}): environment variables and the working directory are not read (the "
            "expanded URDF is attached to the log); give the value in robot.yaml's "
            "xacro_args and use $(arg NAME)"
        )
    raise _refuse(f"$({body}): unknown substitution '{command}'")


# --- one expansion --------------------------------------------------------------------------------


@contextmanager
def _installed(box: Sandbox) -> Iterator[None]:
    """xacro's evaluation, extension and file functions swapped for the sandbox's."""
    import xacro

    saved = (xacro.safe_eval, xacro.eval_extension, xacro.parse)
    original_parse = xacro.parse

    def safe_eval(expr: str, globals: Any, locals: Any = None) -> Any:
        return box.evaluate(expr, globals if locals is None else locals)

    def parse(inp: Any, filename: str | None = None) -> Any:
        if inp is None:  # a file: the root xacro or an <xacro:include>
            name = os.path.join(xacro.root_dir, filename or "")
            try:
                what = "<xacro:include>" if xacro.filestack[:-1] else "xacro file"
                path = box.check_file(name, what)
            except XacroRefused:
                xacro.filestack.pop()  # as xacro does on a failed open
                raise
            text = path.read_text(encoding="utf-8")
            if "<!DOCTYPE" in text or "<!ENTITY" in text:
                raise XacroRefused(f"{name}: declares a DOCTYPE or entity (remove it)")
            return original_parse(text)
        return original_parse(inp, filename)

    xacro.safe_eval = safe_eval
    xacro.eval_extension = lambda s: _extension(box, s)
    xacro.parse = parse
    try:
        yield
    finally:
        xacro.safe_eval, xacro.eval_extension, xacro.parse = saved


def expand(xacro_file: Path, args: dict[str, str], roots: list[Path], packages: list[Path]) -> str:
    """The URDF text of `xacro_file` expanded with `args` in the sandbox; files are read only
    below `roots`, `$(find PKG)` looks in `packages`. Raises XacroRefused or xacro's errors."""
    import xacro

    box = Sandbox(roots, packages)
    with _LOCK, _installed(box):
        try:
            doc = xacro.process_file(str(xacro_file), mappings=dict(args))
        except Exception as exc:  # xacro's XacroException, ours, and the evaluation's errors
            where = next((f for f in reversed(xacro.filestack or []) if f), str(xacro_file))
            text = str(exc).strip() or type(exc).__name__
            at = "" if where == str(xacro_file) else f"in {where}: "
            raise XacroRefused(f"{at}{text}") from None
    return doc.toxml()
