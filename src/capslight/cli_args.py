"""``key=value`` arguments of the capslight command lines, parsed against a typed dataclass; ``--help`` from it.

Every command line takes Hydra's override grammar, as ``capslight-train`` and ``capslight-eval`` do: ``key=value``
with ``null``, ``true``/``false``, numbers, quoted strings (``'name=my photos'``) and lists (``key=[a,b]``). A
dataclass is the schema: one field per key, its type checked and converted by OmegaConf's structured merge, its
``--help`` line from the field's ``metadata["help"]`` (:func:`option`). Conveniences of a single run, which has
no sweeps: a list key also takes ``a,b`` (Hydra's sweep form) and a lone value as a one-element list; a text key
takes what was typed when the grammar would read it otherwise (``scene=0015``, ``scene=1e3``, a path with commas
or letters outside the grammar's ASCII: ``images=Fotos/Köln``). A
misspelt key fails naming it and listing the valid keys, a value of the wrong type names its key, a required key
(:data:`REQUIRED`) that is not given is named.

Usage::

    @dataclass
    class Args:
        \"\"\"What the command does (the first paragraph of --help).\"\"\"
        out: str = option(REQUIRED, help="folder to write")
        seed: int = option(0, help="random seed")

    def main(argv=None) -> int:
        args, code = parse_command(Args, sys.argv[1:] if argv is None else argv, "capslight-x")
        if args is None:
            return code  # 0 after --help, 2 after a usage error (printed to stderr)
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import types
import typing
from collections.abc import Sequence
from typing import Any, TypeVar

__all__ = ["REQUIRED", "UsageError", "option", "parse_args", "parse_command", "render_help", "schema_keys",
           "wants_help"]

REQUIRED: Any = "???"  # omegaconf.MISSING: a key without a default, that the command line must give
T = TypeVar("T")


class UsageError(ValueError):
    """A command line that does not fit its schema (unknown or missing key, bad value, not ``key=value``)."""


def option(default: Any = REQUIRED, *, help: str, factory: Any = None) -> Any:
    """A dataclass field of a command-line schema: its default (:data:`REQUIRED`: none), or ``factory`` for a
    mutable one, and the one-line ``help`` that ``--help`` shows."""
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata={"help": help})
    return dataclasses.field(default=default, metadata={"help": help})


def wants_help(argv: Sequence[str]) -> bool:
    return any(a in ("-h", "--help") for a in argv)


def schema_keys(schema: type) -> list[str]:
    return [f.name for f in dataclasses.fields(schema)]


# ----------------------------------------------------------------------------------------------------- types
def _strip_optional(tp: Any) -> tuple[Any, bool]:
    """``X | None`` -> ``(X, True)``; anything else ``(tp, False)``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0], True
    return tp, False


def _is_sequence(tp: Any) -> bool:
    return typing.get_origin(_strip_optional(tp)[0]) in (list, tuple)


def _type_name(tp: Any) -> str:
    inner, optional = _strip_optional(tp)
    if optional:
        return f"{_type_name(inner)} | None"
    origin = typing.get_origin(tp)
    if origin in (list, tuple, dict):
        args = ", ".join("..." if a is Ellipsis else _type_name(a) for a in typing.get_args(tp))
        return f"{origin.__name__}[{args}]"
    return getattr(tp, "__name__", str(tp).replace("typing.", ""))


def _hints(schema: type) -> dict[str, Any]:
    return typing.get_type_hints(schema)


def _value_text(v: Any) -> str:
    """A value as the grammar writes it (``null``, ``true``, ``[a,b]``)."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, list | tuple):
        return "[" + ",".join(_value_text(x) for x in v) + "]"
    if isinstance(v, str) and v == "":
        return "''"
    return str(v)


def _default_text(f: dataclasses.Field) -> str:
    if f.default_factory is not dataclasses.MISSING:
        return _value_text(f.default_factory())
    if f.default is dataclasses.MISSING or f.default == REQUIRED:
        return "(required)"
    return _value_text(f.default)


# ------------------------------------------------------------------------------------------------------ help
def render_help(schema: type, prog: str, description: str | None = None, usage: str | None = None) -> str:
    """``usage``, the description (default: the schema's docstring) and one line per key: name, type, default,
    help; the required keys first."""
    fields = sorted(dataclasses.fields(schema), key=lambda f: f.default != REQUIRED)  # stable: else field order
    hints = _hints(schema)
    doc = description if description is not None else inspect.cleandoc(schema.__doc__ or "")
    rows = [(f.name, _type_name(hints[f.name]), _default_text(f), f.metadata.get("help", "")) for f in fields]
    w = [max(len(r[i]) for r in rows) for i in range(3)] if rows else [0, 0, 0]
    lines = [f"usage: {usage or prog + ' [key=value ...]'}", ""]
    if doc:
        lines += [doc, ""]
    lines.append("keys (Hydra override grammar: key=value, null, true/false, [a,b], 'quoted text'):")
    for name, tp, default, text in rows:
        lines.append(f"  {name:<{w[0]}}  {tp:<{w[1]}}  {default:<{w[2]}}  {text}".rstrip())
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------------- parse
def _unknown(key: str, keys: list[str]) -> UsageError:
    near = difflib.get_close_matches(key, keys, n=1)
    hint = f" (did you mean {near[0]}?)" if near else ""
    return UsageError(f"unknown key {key!r}{hint}; valid keys: {', '.join(keys)} (--help describes them)")


def _parse_one(arg: str, keys: list[str], hints: dict[str, Any], parser: Any) -> tuple[str, Any]:
    if arg.startswith("-"):
        flag = arg.lstrip("-").split("=", 1)[0].replace("-", "_")
        hint = f": write {flag}=..." if flag in keys else f"; valid keys: {', '.join(keys)}"
        raise UsageError(f"{arg!r}: this command takes key=value arguments, not flags{hint}")
    if "=" not in arg:
        raise UsageError(f"argument {arg!r} is not key=value; valid keys: {', '.join(keys)}")
    name, _, raw = arg.partition("=")
    text_key = name in keys and _strip_optional(hints[name])[0] is str
    try:
        ov = parser.parse_override(arg)
    except Exception as e:  # hydra's grammar error: its message shows where the text fails
        if text_key:  # a path with letters, commas or signs outside the grammar: as typed
            return name, raw
        raise UsageError(f"argument {arg!r} is not key=value in Hydra's override grammar ({e}); quote a value "
                         "with spaces or brackets: key='a value'") from None
    key = ov.key_or_group
    if ov.is_add() or ov.is_delete() or ov.package is not None:
        raise UsageError(f"argument {arg!r}: only key=value (no +, ~ or @package); valid keys: {', '.join(keys)}")
    if key not in keys:
        raise _unknown(key, keys)
    tp = hints[key]
    value = ov.value()
    if ov.is_sweep_override() and text_key:
        return key, raw  # a text with commas (a file name): as typed
    if ov.is_sweep_override():
        sweep = value
        if not _is_sequence(tp) or type(sweep).__name__ != "ChoiceSweep" or not sweep.simple_form:
            raise UsageError(f"{key}: {arg.split('=', 1)[1]!r} is a sweep; this command runs once: give one value "
                             f"(a list as {key}=[a,b], a text with commas quoted: {key}='a,b')")
        value = list(sweep.list)
    elif _is_sequence(tp) and value is not None and not isinstance(value, list):
        value = [value]  # a lone value of a list key: a list of one
    elif _strip_optional(tp)[0] is str and isinstance(value, int | float | bool):
        value = raw  # a text key keeps what was typed: scene=1e3 is "1e3", not "1000.0"
    return key, value


def parse_args(schema: type[T], argv: Sequence[str]) -> T:
    """``argv`` (``key=value`` words) merged over ``schema``'s defaults; an instance of ``schema``.

    Raises:
        UsageError: a word that is not ``key=value``, an unknown key (the valid keys are listed), a value of the
            wrong type (its key named), a required key not given.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    keys = schema_keys(schema)
    hints = _hints(schema)
    parser = OverridesParser.create()
    given: dict[str, Any] = {}
    for arg in argv:
        key, value = _parse_one(arg, keys, hints, parser)
        given[key] = value  # a key given twice: the last one
    cfg = OmegaConf.structured(schema)
    for key, value in given.items():
        try:
            cfg = OmegaConf.merge(cfg, {key: value})
        except OmegaConfBaseException as e:
            msg = str(e).splitlines()[0]
            hint = " (null is written null)" if value in ("None", "none") else ""
            raise UsageError(f"bad value for {key} ({_type_name(hints[key])}): {_value_text(value)}: {msg}{hint}"
                             ) from None
    missing = [k for k in keys if OmegaConf.is_missing(cfg, k)]
    if missing:
        raise UsageError(f"missing required key(s): {', '.join(f'{k}=...' for k in missing)}")
    out = OmegaConf.to_object(cfg)
    for key in keys:  # OmegaConf keeps tuples as lists: back to tuples, fixed lengths checked
        inner = _strip_optional(hints[key])[0]
        value = getattr(out, key)
        if typing.get_origin(inner) is tuple and value is not None:
            args = typing.get_args(inner)
            if args and Ellipsis not in args and len(value) != len(args):
                raise UsageError(f"bad value for {key} ({_type_name(hints[key])}): {_value_text(value)}: "
                                 f"{len(args)} values expected, {len(value)} given")
            setattr(out, key, tuple(value))
    return out  # type: ignore[return-value]


def parse_command(schema: type[T], argv: Sequence[str], prog: str, usage: str | None = None) -> tuple[T | None, int]:
    """A command's ``argv``: ``(args, 0)``; or ``(None, 0)`` after printing ``--help``, ``(None, 2)`` after printing
    the usage error (``prog: message``) to stderr."""
    import sys

    if wants_help(argv):
        print(render_help(schema, prog, usage=usage))
        return None, 0
    try:
        return parse_args(schema, argv), 0
    except UsageError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return None, 2
