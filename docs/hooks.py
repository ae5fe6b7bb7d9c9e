"""MkDocs hooks of the documentation site: the config reference is generated from the schema.

The page ``config-reference.md`` holds the line ``<!-- config-fields -->``; at build time it is
replaced by one table per config section, rendered from the pydantic models of
:mod:`ballplate_cli.config` (:class:`~ballplate_cli.config.SimulationConfig` and the sections it
nests): every field's dotted path, its type and constraints, its default and its description.
Types, constraints and defaults come from the models themselves; descriptions from the
``Parameters`` section of each model's numpydoc docstring. A field without a description stops
the build, so the page cannot fall behind the schema.
"""

from __future__ import annotations

import importlib.util
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any, NamedTuple

import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pydantic import BaseModel  # noqa: E402
from pydantic_core import PydanticUndefined  # noqa: E402

MARKER = "<!-- config-fields -->"


class SchemaField(NamedTuple):
    """One config field as the reference shows it."""

    path: str
    type: str
    default: Any
    description: str
    section: type[BaseModel] | None  # the nested section's model, for a section field


# --------------------------------------------------------------------------------------------
# Docstrings
# --------------------------------------------------------------------------------------------

def _load_roles():
    spec = importlib.util.spec_from_file_location("griffe_rst_roles",
                                                  Path(__file__).with_name("griffe_rst_roles.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.rst_roles_to_markdown


_rst_roles_to_markdown = _load_roles()


def _markdown(text: str) -> str:
    """reStructuredText inline markup of a docstring as Markdown (roles and literals as code)."""
    text = _rst_roles_to_markdown(text).replace("``", "`")
    # a bare bar would end the table cell (inside a code span Python-Markdown keeps it)
    parts = re.split(r"(`[^`]*`)", text)
    return "".join(p if p.startswith("`") else p.replace("|", "&#124;") for p in parts)


def parameter_docs(model: type[BaseModel]) -> dict[str, tuple[str, str]]:
    """``{field: (type text, description)}`` from the model's numpydoc ``Parameters`` section."""
    doc = (model.__doc__ or "").expandtabs()
    lines = doc.splitlines()
    out: dict[str, tuple[str, str]] = {}
    try:
        start = next(i for i, ln in enumerate(lines)
                     if ln.strip() == "Parameters" and i + 1 < len(lines)
                     and set(lines[i + 1].strip()) == {"-"})
    except StopIteration:
        return out
    indent = len(lines[start]) - len(lines[start].lstrip())
    names: list[str] = []
    kind, desc = "", []

    def flush() -> None:
        for name in names:
            out[name] = (kind, " ".join(desc))

    for i in range(start + 2, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        level = len(line) - len(line.lstrip())
        if level <= indent and i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}:
            break  # the next section (Attributes, Notes, ...)
        if level <= indent:
            flush()
            head, _, kind = line.strip().partition(" : ")
            names, desc = [n.strip() for n in head.split(",")], []
        else:
            desc.append(line.strip())
    flush()
    return out


def _summary(model: type[BaseModel]) -> str:
    return (model.__doc__ or "").strip().splitlines()[0].strip() if model.__doc__ else ""


# --------------------------------------------------------------------------------------------
# Types, constraints and defaults
# --------------------------------------------------------------------------------------------

_NAMES = {float: "number", int: "integer", str: "text", bool: "boolean", Any: "any value"}


def _constraints(metadata: list[Any]) -> list[str]:
    out = []
    for m in metadata:
        for inner in getattr(m, "metadata", [m]):  # a FieldInfo inside Annotated carries its own
            for attr, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
                value = getattr(inner, attr, None)
                if value is not None and type(inner).__name__ in ("Gt", "Ge", "Lt", "Le"):
                    out.append(f"{sign} {value:g}")
            if type(inner).__name__ == "MinLen" and inner.min_length == 1:
                out.append("not empty")
    return out


def _section_model(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    return None


def render_type(annotation: Any, metadata: list[Any] = ()) -> str:
    """A field's annotation and constraints in words, e.g. ``number (> 0) or `null```."""
    metadata = list(metadata)
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        base, *meta = typing.get_args(annotation)
        return render_type(base, meta + metadata)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(annotation)
        parts = [render_type(a, metadata) for a in args if a is not type(None)]
        return " or ".join(parts) + (" or `null`" if type(None) in args else "")
    if origin is typing.Literal:
        return "one of " + ", ".join(f"`{v}`" for v in typing.get_args(annotation))
    if origin is list:
        (item,) = typing.get_args(annotation)
        return f"list of {render_type(item)}"
    if origin is dict:
        key, value = typing.get_args(annotation)
        return f"mapping of {render_type(key)} to {render_type(value)}"
    model = _section_model(annotation)
    if model is not None:
        return "section"
    name = _NAMES.get(annotation) or getattr(annotation, "__name__", str(annotation))
    limits = _constraints(metadata)
    return f"{name} ({', '.join(limits)})" if limits else name


def _default(info: Any) -> Any:
    if info.default is not PydanticUndefined:
        return info.default
    if info.default_factory is not None:
        return info.default_factory()
    return PydanticUndefined


def _yaml_value(value: Any) -> str:
    if isinstance(value, BaseModel):
        return ""
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    return text.removesuffix("\n...").removesuffix("...").strip()


def _plant_parameter_defaults() -> dict[str, str]:
    """What a ``plant.params`` field left at ``null`` means: the default of
    :class:`~ballplate_cli.model.params.PlantParameters` it keeps."""
    import dataclasses

    from ballplate_cli.model.params import PlantParameters

    out = {}
    for f in dataclasses.fields(PlantParameters):
        value = f.default
        out[f"plant.params.{f.name}"] = "2 I_p" if value is None else f"`{value:g}`"
    return out


def _dynamic_choices(path: str) -> list[str] | None:
    """Allowed values that are not in the annotation but in a registry (filled at import)."""
    if path == "controller.kind":
        from ballplate_cli.control import registry

        return list(registry.kinds())
    return None


def schema_fields() -> list[SchemaField]:
    """Every field of the config schema, depth first, each section before its fields.

    Raises
    ------
    ValueError
        Naming every field whose model's docstring does not describe it.
    """
    from ballplate_cli.config import SimulationConfig

    missing: list[str] = []
    fields = _fields(SimulationConfig, "", missing)
    if missing:
        raise ValueError(f"config fields without a description in their model's docstring "
                         f"(Parameters section): {', '.join(missing)}")
    return fields


def _fields(model: type[BaseModel], prefix: str, missing: list[str]) -> list[SchemaField]:
    docs = parameter_docs(model)
    out: list[SchemaField] = []
    for name, info in model.model_fields.items():
        path = prefix + name
        section = _section_model(info.annotation)
        doc_type, description = docs.get(name, ("", ""))
        if section is not None and not description:
            description = _summary(section)
        if not description:
            missing.append(path)
        choices = _dynamic_choices(path)
        if choices:
            kind = "one of " + ", ".join(f"`{c}`" for c in choices)
        elif info.annotation is Any or Any in typing.get_args(info.annotation):
            kind = doc_type  # free-form fields: the docstring says what they take
        else:
            kind = render_type(info.annotation, info.metadata)
        out.append(SchemaField(path, kind, _default(info), description, section))
        if section is not None:
            out.extend(_fields(section, path + ".", missing))
    return out


# --------------------------------------------------------------------------------------------
# The page
# --------------------------------------------------------------------------------------------

def _anchor(path: str) -> str:
    return path.replace(".", "-") if path else "top-level"


def render_fields() -> str:
    """One table per section: field, type, default, description."""
    fields = schema_fields()
    groups: dict[str, list[SchemaField]] = {"": []}
    for f in fields:
        groups.setdefault(f.path.rpartition(".")[0], []).append(f)
        if f.section is not None:
            groups.setdefault(f.path, [])
    by_path = {f.path: f for f in fields}
    plant_defaults = _plant_parameter_defaults()
    out = []
    for group, rows in groups.items():
        title = f"`{group}`" if group else "Top level"
        out.append(f"### {title} {{#{_anchor(group)}}}\n")
        if group:
            out.append(_markdown(_summary(by_path[group].section)) + "\n")
        out.append("| field | type | default | description |")
        out.append("|---|---|---|---|")
        for f in rows:
            if f.section is not None:
                kind, default = f"section, see [`{f.path}`](#{_anchor(f.path)})", ""
            else:
                kind = _markdown(f.type)
                value = _yaml_value(f.default)
                default = f"`{value}`" if value else ""
                if f.path in plant_defaults:
                    default += f": {plant_defaults[f.path]}"
            out.append(f"| `{f.path}` | {kind} | {default} | "
                       f"{_markdown(f.description)} |")
        out.append("")
    return "\n".join(out)


_CODE = re.compile(r"`[^`]+`")


def _table_code_pipes(markdown: str) -> str:
    """``\\|`` inside a code span of a table row as a plain ``|``.

    GitHub needs the escape to keep such a pipe in its cell; Python-Markdown keeps a pipe inside
    a code span in its cell anyway, and would print the backslash.
    """
    lines = markdown.split("\n")
    for i, line in enumerate(lines):
        if line.startswith("|") and "\\|" in line:
            lines[i] = _CODE.sub(lambda m: m.group(0).replace("\\|", "|"), line)
    return "\n".join(lines)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """MkDocs hook: fill the config reference's marker; unescape pipes in table code spans."""
    if MARKER in markdown:
        markdown = markdown.replace(
            MARKER, f'<div class="config-fields" markdown>\n\n{render_fields()}\n</div>')
    return _table_code_pipes(markdown)
