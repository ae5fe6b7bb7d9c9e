"""The one YAML reader of the product: config files, study files, ``--set`` and ``--grid`` values.

Every YAML text the product reads - a configuration file, a study file, the value of a
``--set path=value`` override and each value of a ``--grid field=v1,v2,...`` axis - goes through
:class:`YamlLoader`, so the same text gives the same value wherever it is written
(``1e7`` is the float 10000000.0 in a file, in ``--set`` and in ``--grid``, also inside a list
such as ``[1e7, 1e8]``).

Scalars are resolved with the YAML 1.2 core schema:

* null: ``null``, ``Null``, ``NULL``, ``~`` and the empty value;
* booleans: ``true``/``True``/``TRUE``, ``false``/``False``/``FALSE`` (``yes``, ``no``, ``on``
  and ``off`` are strings);
* integers: decimal ``[-+]?[0-9]+`` (``010`` is ten), ``0o17`` (octal), ``0x1F`` (hex);
* floats: ``0.5``, ``.5``, ``1.``, ``1e7``, ``1e-3``, ``2.5E+2``, ``.inf``, ``-.inf``, ``.nan``;
* everything else, including dates, is a string.

Mappings reject duplicate keys (a repeated key would silently drop the first value).

Public API
----------
YamlLoader
    The safe PyYAML loader with these rules.
load_yaml(text)
    Parse a YAML document.
parse_value(text)
    Parse one value (a scalar or a flow collection); ``ValueError`` with a one-line message.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

__all__ = ["YamlLoader", "load_yaml", "parse_value"]

#: Implicit tags whose YAML 1.1 rules (PyYAML's default) are replaced by the YAML 1.2 core ones.
_REPLACED_TAGS = {"tag:yaml.org,2002:bool", "tag:yaml.org,2002:int", "tag:yaml.org,2002:float",
                  "tag:yaml.org,2002:timestamp"}


class YamlLoader(yaml.SafeLoader):
    """Safe YAML loader: YAML 1.2 core schema scalars, duplicate mapping keys rejected."""

    yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag not in _REPLACED_TAGS]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        """Construct a mapping; raise ``ConstructorError`` on a repeated key.

        Parameters
        ----------
        node : yaml.MappingNode
            The mapping node.
        deep : bool
            Construct nested objects at once (PyYAML's meaning).

        Returns
        -------
        dict
            The mapping.
        """
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:
                duplicate = False
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    f"found duplicate key {key!r}", key_node.start_mark)
            try:
                seen[key] = True
            except TypeError:
                pass
        return super().construct_mapping(node, deep=deep)


def _construct_int(loader: YamlLoader, node: yaml.ScalarNode) -> int:
    """A YAML 1.2 core integer: decimal (leading zeros allowed), ``0o`` octal or ``0x`` hex."""
    text = loader.construct_scalar(node)
    if text[:2] in ("0o", "0x"):
        return int(text[2:], 8 if text[1] == "o" else 16)
    return int(text, 10)


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"),
    list("tTfF"))
YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:int", re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$"),
    list("-+0123456789"))
YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
               r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),
    list("-+0123456789."))
YamlLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)


def load_yaml(text: str) -> Any:
    """Parse a YAML document with :class:`YamlLoader`.

    Parameters
    ----------
    text : str
        The document, e.g. the contents of a configuration or study file.

    Returns
    -------
    object
        The parsed document (``None`` for an empty one).

    Raises
    ------
    yaml.YAMLError
        On a syntax error or a duplicate mapping key; its ``problem_mark`` gives the line.
    """
    return yaml.load(text, Loader=YamlLoader)  # noqa: S506 - YamlLoader is a SafeLoader


def parse_value(text: str) -> Any:
    """Parse one value as written after ``=`` in ``--set`` or between the commas of ``--grid``.

    Parameters
    ----------
    text : str
        A YAML scalar or flow collection: ``2``, ``1e-3``, ``step``, ``null``, ``'a,b'``,
        ``[1e7, 1e8, 1e6, 0.5, 0.1]``, ``{x: 0.1}``. Surrounding whitespace is ignored; an
        empty text is ``None``.

    Returns
    -------
    object
        The value, resolved as a YAML file would resolve it (see the module docstring).

    Raises
    ------
    ValueError
        When the text is not valid YAML; the message is one line naming the problem.
    """
    text = text.strip()
    if not text:
        return None
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ValueError(f"cannot parse {text!r} as a YAML value: {problem}") from None
