"""The config reference, read from the schema: every key, its default, what it allows and
what it means.

The schema's dataclasses (:mod:`torchrl_pc.training.config`,
:class:`~torchrl_pc.agents.config.AgentConfig`, the sweep's
:class:`~torchrl_pc.training.sweep.SweepConfig`) hold each key once: its default as the
field's, its meaning as the docstring written under the field, and what it allows in the
``check_choice`` / ``check_range`` / ``check_int`` call of ``__post_init__`` that
validates it. This module reads those three (the checks from the source, so the reference
says what the code refuses, not a copy of it) for ``torchrl-pc keys`` and the docs'
config page.

Examples
--------
>>> rows = {k.key: k for k in config_keys("loss")}
>>> rows["loss.gamma"].default, rows["loss.gamma"].allowed
('0.9', '[0.0, 1.0)')
>>> rows["loss.target_update"].allowed
'soft | hard'
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import sys
import textwrap
from dataclasses import dataclass
from typing import get_type_hints

from torchrl_pc.validation import ValidationError

__all__ = ["ConfigKey", "config_keys", "sections", "format_keys", "markdown_keys"]


@dataclass(frozen=True)
class ConfigKey:
    """One key of the schema."""

    key: str
    """Dotted, as the command line writes it (``env.num_envs``)."""
    default: str
    """The schema's default, as YAML would write it."""
    allowed: str
    """What the key's check allows (a range, the choices), or its type."""
    description: str
    """The field's docstring, on one line."""


def _schema() -> dict[str, type]:
    """Section name (dotted, ``""`` for the top level) -> its dataclass."""
    from torchrl_pc.training.config import (
        FamilyConfig,
        StateSpaceConfig,
        TrainConfig,
        TransferFunctionConfig,
    )
    from torchrl_pc.training.sweep import SweepConfig

    subsections = {
        "plant": {"plant.tf": TransferFunctionConfig, "plant.ss": StateSpaceConfig,
                  "plant.family": FamilyConfig},
    }  # fmt: skip
    schema = {"": TrainConfig}
    for f in dataclasses.fields(TrainConfig):
        kind = _dataclass_of(f)
        if kind is not None:
            schema[f.name] = kind
            schema.update(subsections.get(f.name, {}))
    schema["sweep"] = SweepConfig
    return schema


def _dataclass_of(f: dataclasses.Field) -> type | None:
    if f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(f.default_factory):
        return f.default_factory
    return None


def sections() -> list[str]:
    """The sections ``torchrl-pc keys <section>`` accepts (``top`` for the run-level keys)."""
    return ["top", *[s for s in _schema() if s]]


def config_keys(section: str | None = None) -> list[ConfigKey]:
    """Every leaf key of the schema (or of one section and its subsections), in order.

    Parameters
    ----------
    section : str, optional
        ``env``, ``plant.family``, ... (see :func:`sections`); ``top`` for the run-level
        keys (``seed``, ``resume``, ...); default: all of them, the training schema then
        the sweep's.

    Raises
    ------
    ValidationError
        An unknown section, naming the ones there are.
    """
    schema = _schema()
    if section is not None and section not in sections():
        raise ValidationError(f"unknown section {section!r}; the schema has {sections()}")
    rows = []
    for name, kind in schema.items():
        if (
            section is None
            or name == section
            or name.startswith(f"{section}.")
            or (section == "top" and name == "")
        ):
            rows += _keys_of(name, kind, schema)
    return rows


def _keys_of(section: str, kind: type, schema: dict[str, type]) -> list[ConfigKey]:
    docs = _field_docs(kind)
    allowed = _checked(kind)
    hints = get_type_hints(kind)
    rows = []
    for f in dataclasses.fields(kind):
        key = f"{section}.{f.name}" if section else f.name
        if key in schema:  # a subsection: its own keys follow under its name
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        else:
            default = f.default_factory()
        check = allowed.get(key)
        if check and (default is None or _optional(hints[f.name])):
            check = f"null or {check}"  # the check runs on a value that is given
        elif check and isinstance(default, str) and not check.startswith(default):
            check = f"{default} or {check}"  # a named default (``auto``) beside the values
        rows.append(
            ConfigKey(
                key=key,
                default=_yaml(default),
                allowed=check or _type_name(hints[f.name]),
                description=" ".join(docs.get(f.name, "").split()),
            )
        )
    return rows


def _field_docs(kind: type) -> dict[str, str]:
    """Field name -> the docstring written under it in the class body."""
    body = ast.parse(textwrap.dedent(inspect.getsource(kind))).body[0].body
    docs = {}
    for stmt, after in zip(body, body[1:], strict=False):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[stmt.target.id] = after.value.value
    return docs


def _checked(kind: type) -> dict[str, str]:
    """Key -> what the ``check_*`` call on it in ``__post_init__`` allows."""
    post = getattr(kind, "__post_init__", None)
    if post is None:
        return {}
    tree = ast.parse(textwrap.dedent(inspect.getsource(post)))
    namespace = vars(sys.modules[kind.__module__])
    out = {}
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)):
            continue
        args = node.args
        if not args or not isinstance(args[0], ast.Constant) or not isinstance(args[0].value, str):
            continue
        key, kw = args[0].value, {k.arg: k.value for k in node.keywords}
        if node.func.id == "check_choice" and len(args) == 3:
            choices = eval(compile(ast.Expression(args[2]), "<schema>", "eval"), namespace)  # noqa: S307
            out[key] = " | ".join(str(c) for c in choices)
        elif node.func.id == "check_range":
            lo, hi = _bound(kw.get("low"), key), _bound(kw.get("high"), key)
            lo_open, hi_open = _flag(kw.get("low_open")), _flag(kw.get("high_open"))
            out[key] = (
                "a finite number"
                if lo is None and hi is None
                else (
                    f"{'(' if lo_open or lo is None else '['}{'-inf' if lo is None else lo}, "
                    f"{'inf' if hi is None else hi}{')' if hi_open or hi is None else ']'}"
                )
            )
        elif node.func.id == "check_int":
            low = kw.get("low")
            out[key] = f"integer >= {ast.literal_eval(low) if low is not None else 0}"
        elif node.func.id == "check_hidden":
            out[key] = "list of integers >= 1"
        elif node.func.id == "check_bounds":
            out[key] = "[low, high] (per channel: [[lows], [highs]])"
    return out


def _bound(node: ast.expr | None, key: str):
    """A ``low=`` / ``high=`` argument: a number, or ``self.<field>`` as that key."""
    if node is None:
        return None
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        return f"{key.rsplit('.', 1)[0]}.{node.attr}" if "." in key else node.attr
    return ast.literal_eval(node)


def _flag(node: ast.expr | None) -> bool:
    return node is not None and bool(ast.literal_eval(node))


def _optional(hint) -> bool:
    return type(None) in getattr(hint, "__args__", ())


def _type_name(hint) -> str:
    name = getattr(hint, "__name__", None) if not getattr(hint, "__args__", None) else None
    text = name or str(hint).replace("typing.", "")
    return (
        "any (YAML)" if text == "Any" else text.replace("NoneType", "null").replace("None", "null")
    )


def _yaml(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_yaml(v)}" for k, v in value.items()) + "}"
    return str(value)


def format_keys(rows: list[ConfigKey], *, width: int = 100) -> str:
    """The keys as ``torchrl-pc keys`` prints them: key, default and allowed on one line,
    the description indented under it."""
    lines = []
    for r in rows:
        lines.append(f"{r.key} = {r.default}    ({r.allowed})")
        if r.description:
            lines += textwrap.wrap(r.description, width, initial_indent="    ",
                                   subsequent_indent="    ")  # fmt: skip
    return "\n".join(lines)


def markdown_keys(rows: list[ConfigKey]) -> str:
    """The keys as Markdown tables, one per section (the docs' config reference)."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    out, current = [], None
    for r in rows:
        section = r.key.rsplit(".", 1)[0] if "." in r.key else "top"
        if r.key.startswith("sweep."):
            section = "sweep"
        if section != current:
            current = section
            title = "Run-level keys" if section == "top" else f"`{section}`"
            out += ["", f"## {title}", "", "| key | default | allowed | what it is |",
                    "|---|---|---|---|"]  # fmt: skip
        out.append(
            f"| `{r.key}` | `{cell(r.default)}` | {cell(r.allowed)} | {cell(r.description)} |"
        )
    return "\n".join(out).lstrip("\n") + "\n"
