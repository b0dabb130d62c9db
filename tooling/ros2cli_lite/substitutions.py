"""Launch substitutions `$(name arg ...)` of the ROS 2 XML/YAML launch frontends (a subset)."""
from __future__ import annotations

import ast
import math
import operator
import os
import random
import string
from typing import Any, Callable

from ros2cli_lite import ament
from ros2cli_lite.errors import CliError


class SubstitutionContext:
    """Launch configurations (`arg`/`let` values) and the file being parsed."""

    def __init__(self, variables: dict[str, str] | None = None, file_path: str = '') -> None:
        self.variables: dict[str, str] = dict(variables or {})
        self.file_path = file_path
        self.anon: dict[str, str] = {}

    def child(self, file_path: str | None = None) -> 'SubstitutionContext':
        """Return a scoped copy (a group with scoped: true, or an included file)."""
        ctx = SubstitutionContext(self.variables, self.file_path if file_path is None else file_path)
        ctx.anon = self.anon
        return ctx


def _truthy(text: str, what: str) -> bool:
    value = text.strip().lower()
    if value in ('true', '1'):
        return True
    if value in ('false', '0'):
        return False
    raise CliError(f"Unknown condition value '{text}' in {what}: expected true/false/1/0")


# --- restricted Python expression evaluation for $(eval ...) ---------------

_BIN_OPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod, ast.Pow: operator.pow,
}
_UNARY_OPS: dict[type, Callable[[Any], Any]] = {ast.USub: operator.neg, ast.UAdd: operator.pos,
                                                 ast.Not: operator.not_}
_CMP_OPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq, ast.NotEq: operator.ne, ast.Lt: operator.lt, ast.LtE: operator.le,
    ast.Gt: operator.gt, ast.GtE: operator.ge, ast.In: lambda a, b: a in b, ast.NotIn: lambda a, b: a not in b,
}
_FUNCTIONS: dict[str, Callable[..., Any]] = {
    'abs': abs, 'min': min, 'max': max, 'round': round, 'int': int, 'float': float, 'str': str,
    'bool': bool, 'len': len,
}
_NAMES = {'True': True, 'False': False, 'None': None, 'pi': math.pi, 'e': math.e, 'inf': math.inf}


def _eval_node(node: ast.AST) -> Any:
    if isinstance(node, ast.Expression):
        return _eval_node(node.body)
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.BinOp) and type(node.op) in _BIN_OPS:
        left, right = _eval_node(node.left), _eval_node(node.right)
        if isinstance(node.op, ast.Pow) and isinstance(right, (int, float)) and abs(right) > 100:
            raise ValueError('exponent too large')
        return _BIN_OPS[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY_OPS:
        return _UNARY_OPS[type(node.op)](_eval_node(node.operand))
    if isinstance(node, ast.BoolOp):
        values = [_eval_node(v) for v in node.values]
        result = values[0]
        for value in values[1:]:
            result = (result and value) if isinstance(node.op, ast.And) else (result or value)
        return result
    if isinstance(node, ast.Compare):
        left = _eval_node(node.left)
        for op, comparator in zip(node.ops, node.comparators):
            right = _eval_node(comparator)
            if type(op) not in _CMP_OPS or not _CMP_OPS[type(op)](left, right):
                return False
            left = right
        return True
    if isinstance(node, ast.IfExp):
        return _eval_node(node.body) if _eval_node(node.test) else _eval_node(node.orelse)
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_eval_node(e) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == 'math' \
            and not node.attr.startswith('_'):
        return getattr(math, node.attr)
    if isinstance(node, ast.Call) and not node.keywords:
        func = node.func
        if isinstance(func, ast.Name) and func.id in _FUNCTIONS:
            target = _FUNCTIONS[func.id]
        elif isinstance(func, ast.Name) and hasattr(math, func.id) and not func.id.startswith('_'):
            target = getattr(math, func.id)  # launch's eval imports math's names
        elif isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name) and func.value.id == 'math' \
                and not func.attr.startswith('_'):
            target = getattr(math, func.attr)
        else:
            raise ValueError(f'call not allowed: {ast.unparse(func)}')
        return target(*[_eval_node(a) for a in node.args])
    raise ValueError(f'expression not allowed: {ast.unparse(node)}')


def restricted_eval(expression: str) -> Any:
    """Evaluate arithmetic / comparison / boolean Python expressions (no names but math's)."""
    try:
        return _eval_node(ast.parse(expression.strip(), mode='eval'))
    except (SyntaxError, ValueError, TypeError, ZeroDivisionError, OverflowError, AttributeError) as exc:
        raise CliError(f"Invalid $(eval) expression '{expression}': {exc}") from None


# --- parsing of "$(...)" ----------------------------------------------------

def _evaluate(name: str, args: list[str], ctx: SubstitutionContext) -> str:
    if name == 'var':
        if len(args) != 1:
            raise CliError(f'$(var) takes one argument, got {args}')
        if args[0] not in ctx.variables:
            raise CliError(f"launch configuration '{args[0]}' does not exist")
        return ctx.variables[args[0]]
    if name in ('env', 'optenv'):
        if not 1 <= len(args) <= 2:
            raise CliError(f'$({name}) takes one or two arguments, got {args}')
        if args[0] in os.environ:
            return os.environ[args[0]]
        if len(args) == 2:
            return args[1]
        if name == 'optenv':
            return ''
        raise CliError(f"environment variable '{args[0]}' does not exist")
    if name in ('find-pkg-share', 'find-pkg-prefix'):
        if len(args) != 1:
            raise CliError(f'$({name}) takes one argument, got {args}')
        try:
            return ament.package_share(args[0]) if name == 'find-pkg-share' else ament.package_prefix(args[0])
        except CliError:
            raise CliError(f"\"package '{args[0]}' not found, searching: {ament.prefixes()}\"") from None
    if name == 'find-exec':
        import shutil
        found = shutil.which(args[0]) if len(args) == 1 else None
        if found is None:
            raise CliError(f"executable '{' '.join(args)}' not found on the PATH")
        return found
    if name == 'dirname':
        return os.path.dirname(ctx.file_path)
    if name == 'filename':
        return os.path.basename(ctx.file_path)
    if name == 'anon':
        if len(args) != 1:
            raise CliError(f'$(anon) takes one argument, got {args}')
        if args[0] not in ctx.anon:
            suffix = ''.join(random.choice(string.ascii_lowercase + string.digits) for _ in range(10))
            ctx.anon[args[0]] = f'{args[0]}_{os.getpid()}_{suffix}'
        return ctx.anon[args[0]]
    if name == 'eval':
        if len(args) != 1:
            raise CliError(f'$(eval) takes one (quoted) argument, got {args}')
        return str(restricted_eval(args[0]))
    if name == 'not':
        return 'false' if _truthy(args[0] if args else '', '$(not)') else 'true'
    if name in ('and', 'or'):
        values = [_truthy(a, f'$({name})') for a in args]
        return str(all(values) if name == 'and' else any(values)).lower()
    if name == 'equals':
        if len(args) != 2:
            raise CliError(f'$(equals) takes two arguments, got {args}')
        return str(args[0] == args[1]).lower()
    raise CliError(f"Unknown substitution '$({name})'")


def _parse_sub(text: str, i: int, ctx: SubstitutionContext) -> tuple[str, int]:
    """Parse from just after '$(' to the matching ')'; return (value, index after ')')."""
    start = i
    while i < len(text) and not text[i].isspace() and text[i] != ')':
        i += 1
    name = text[start:i]
    args: list[str] = []
    while True:
        while i < len(text) and text[i].isspace():
            i += 1
        if i >= len(text):
            raise CliError(f"Unterminated substitution in '{text}'")
        if text[i] == ')':
            return _evaluate(name, args, ctx), i + 1
        parts: list[str] = []
        quote = text[i] if text[i] in '\'"' else None
        if quote:
            i += 1
        while True:
            if i >= len(text):
                raise CliError(f"Unterminated substitution in '{text}'")
            ch = text[i]
            if ch == '\\' and i + 1 < len(text) and text[i + 1] in '$\'"\\':
                parts.append(text[i + 1])
                i += 2
            elif text.startswith('$(', i):
                value, i = _parse_sub(text, i + 2, ctx)
                parts.append(value)
            elif quote and ch == quote:
                i += 1
                break
            elif not quote and (ch.isspace() or ch == ')'):
                break
            else:
                parts.append(ch)
                i += 1
        args.append(''.join(parts))


def substitute(value: Any, ctx: SubstitutionContext) -> Any:
    """Return value with every `$(...)` in its strings evaluated (lists/dicts recursively)."""
    if isinstance(value, list):
        return [substitute(v, ctx) for v in value]
    if isinstance(value, dict):
        return {k: substitute(v, ctx) for k, v in value.items()}
    if not isinstance(value, str):
        return value
    out: list[str] = []
    i = 0
    while i < len(value):
        if value.startswith('\\$(', i):
            out.append('$(')
            i += 3
        elif value.startswith('$(', i):
            result, i = _parse_sub(value, i + 2, ctx)
            out.append(result)
        else:
            out.append(value[i])
            i += 1
    return ''.join(out)


def condition_holds(entity: dict, ctx: SubstitutionContext, what: str) -> bool:
    """Evaluate an entity's `if:` / `unless:` attributes."""
    for key, wanted in (('if', True), ('unless', False)):
        if key in entity:
            raw = entity[key]
            value = raw if isinstance(raw, bool) else _truthy(str(substitute(str(raw), ctx)), f"'{key}' of {what}")
            if value != wanted:
                return False
    return True
