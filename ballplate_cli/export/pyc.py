"""Translate the plant's plain numeric Python functions into C99, statement for statement.

The sliding-mode law calls functions generated from the symbolic derivation
(:mod:`ballplate_cli.model._generated.plant_code`) and the decoupled model of
:mod:`ballplate_cli.model.plant`. They are straight-line code over floats: assignments of
arithmetic expressions and ``sin``/``cos``/``sqrt`` calls to locals and to ``out[i]``. The
export translates their Python source (the very functions the compiled loop runs) rather than
re-deriving them, so the C code cannot drift from the model. Anything outside that subset is
refused with :class:`TranslationError`.
"""

from __future__ import annotations

import ast
import inspect
import textwrap

MATH = {"sin": "BP_SIN", "cos": "BP_COS", "sqrt": "BP_SQRT", "exp": "BP_EXP", "floor": "BP_FLOOR"}
_OPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}


class TranslationError(ValueError):
    """The function uses Python outside the straight-line float subset the translator knows."""


def literal(value: float, single: bool) -> str:
    """A C floating literal of ``value`` (shortest round-trip form; ``f`` suffix in single)."""
    text = repr(float(value))
    if text in ("inf", "-inf", "nan"):
        raise TranslationError(f"non-finite constant {text}")
    if "e" not in text and "." not in text:
        text += ".0"
    return text + ("f" if single else "")


class _Expr:
    def __init__(self, single: bool, arrays: set[str], strides: dict[str, int] | None = None,
                 indices: dict[str, int] | None = None):
        self.single = single
        self.arrays = arrays
        self.strides = strides or {}
        self.indices = indices or {}  # module-level integer constants usable as indices

    def __call__(self, node: ast.expr) -> str:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return literal(node.value, self.single)
        if isinstance(node, ast.Name):
            return node.id
        if isinstance(node, ast.Subscript):
            return self.subscript(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            return f"({'-' if isinstance(node.op, ast.USub) else '+'}{self(node.operand)})"
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return f"({self(node.left)} {_OPS[type(node.op)]} {self(node.right)})"
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            exp = node.right
            if isinstance(exp, ast.Constant) and exp.value == 2:
                base = self(node.left)
                return f"({base} * {base})"
            return f"BP_POW({self(node.left)}, {self(exp)})"
        if isinstance(node, ast.Call) and not node.keywords and len(node.args) == 1:
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", None)
            if isinstance(node.func, ast.Attribute) and getattr(node.func.value, "id", None) not in ("np", "math"):
                name = None
            if name in MATH:
                return f"{MATH[name]}({self(node.args[0])})"
        raise TranslationError(f"cannot translate {ast.unparse(node)!r}")

    def subscript(self, node: ast.Subscript) -> str:
        if not (isinstance(node.value, ast.Name) and node.value.id in self.arrays):
            raise TranslationError(f"cannot translate {ast.unparse(node)!r}")
        idx = node.slice
        if isinstance(idx, ast.Constant) and isinstance(idx.value, int):
            return f"{node.value.id}[{idx.value}]"
        if isinstance(idx, ast.Name) and idx.id in self.indices:
            return f"{node.value.id}[{self.indices[idx.id]}]"
        stride = self.strides.get(node.value.id)
        if (stride and isinstance(idx, ast.Tuple) and len(idx.elts) == 2
                and all(isinstance(e, ast.Constant) and isinstance(e.value, int) for e in idx.elts)):
            row, col = (e.value for e in idx.elts)
            return f"{node.value.id}[{row * stride + col}]"
        raise TranslationError(f"cannot translate the index of {ast.unparse(node)!r}")


def _targets(stmt: ast.Assign) -> list[tuple[ast.expr, ast.expr]]:
    """(target, value) pairs of a plain or a tuple-unpacking assignment."""
    if len(stmt.targets) != 1:
        raise TranslationError("chained assignment")
    tgt, val = stmt.targets[0], stmt.value
    if isinstance(tgt, ast.Tuple):
        if not isinstance(val, ast.Tuple) or len(val.elts) != len(tgt.elts):
            raise TranslationError(f"cannot translate {ast.unparse(stmt)!r}")
        return list(zip(tgt.elts, val.elts))
    return [(tgt, val)]


def translate(fn, c_name: str, signature: dict[str, str], single: bool) -> str:
    """C99 source of the Python function ``fn`` (a plain function or a numba dispatcher).

    ``signature`` maps each Python argument to its C kind: ``"scalar"`` (a ``bp_real``),
    ``"in"`` (``const bp_real *``), ``"out"`` (``bp_real *``) or ``"out:S"`` (a row-major matrix
    of row length S written as ``M[i, j]``, flattened to ``M[S i + j]``). Locals become
    ``bp_real``; assignments whose value is never read are dropped. An index may be an integer
    literal or a module-level integer constant of ``fn``'s module (``ap[AP_N]``). A final
    ``return expr`` makes the C function return that ``bp_real``.
    """
    strides = {n: int(k.split(":")[1]) for n, k in signature.items() if k.startswith("out:")}
    signature = {n: ("out" if n in strides else k) for n, k in signature.items()}
    py = getattr(fn, "py_func", fn)
    tree = ast.parse(textwrap.dedent(inspect.getsource(py)))
    func = tree.body[0]
    if not isinstance(func, ast.FunctionDef):
        raise TranslationError(f"{py.__name__}: not a function")
    names = [a.arg for a in func.args.args]
    if set(names) != set(signature):
        raise TranslationError(f"{py.__name__}: arguments {names} differ from {sorted(signature)}")
    arrays = {n for n in names if signature[n] in ("in", "out")}
    indices = {k: v for k, v in getattr(py, "__globals__", {}).items()
               if isinstance(v, int) and not isinstance(v, bool)}
    expr = _Expr(single, arrays, strides, indices)
    body = [s for s in func.body if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))]
    result = None
    if body and isinstance(body[-1], ast.Return) and body[-1].value is not None:
        result = body.pop().value
    pairs: list[tuple[ast.expr, ast.expr]] = []
    for stmt in body:
        if not isinstance(stmt, ast.Assign):
            raise TranslationError(f"{py.__name__}: cannot translate {ast.unparse(stmt)!r}")
        pairs.extend(_targets(stmt))
    roots = [v for _, v in pairs] + ([result] if result is not None else [])
    used = {n.id for v in roots for n in ast.walk(v) if isinstance(n, ast.Name)}
    # drop assignments to locals nobody reads, repeatedly (a chain of dead temporaries)
    while True:
        live = [(t, v) for t, v in pairs if not (isinstance(t, ast.Name) and t.id not in used)]
        new_used = {n.id for v in [v for _, v in live] + ([result] if result is not None else [])
                    for n in ast.walk(v) if isinstance(n, ast.Name)}
        if len(live) == len(pairs) and new_used == used:
            break
        pairs, used = live, new_used
    params = []
    for n in names:
        kind = signature[n]
        params.append({"scalar": "bp_real ", "in": "const bp_real *", "out": "bp_real *"}[kind] + n)
    lines = [f"static {'bp_real' if result is not None else 'void'} {c_name}({', '.join(params)})", "{"]
    declared = set(names)
    for tgt, val in pairs:
        if isinstance(tgt, ast.Name):
            if tgt.id in declared:
                raise TranslationError(f"{py.__name__}: {tgt.id} assigned twice")
            declared.add(tgt.id)
            lines.append(f"    const bp_real {tgt.id} = {expr(val)};")
        elif isinstance(tgt, ast.Subscript) and signature.get(getattr(tgt.value, "id", ""), "") == "out":
            lines.append(f"    {expr.subscript(tgt)} = {expr(val)};")
        else:
            raise TranslationError(f"{py.__name__}: cannot assign to {ast.unparse(tgt)!r}")
    if result is not None:
        lines.append(f"    return {expr(result)};")
    unused = [n for n in names if n not in used and signature[n] != "out"]
    for n in unused:
        lines.insert(2, f"    (void){n};")
    lines.append("}")
    return "\n".join(lines) + "\n"
