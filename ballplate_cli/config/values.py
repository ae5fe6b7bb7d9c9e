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

Limits
------
Input is read with bounds, so a hostile or mistaken file is refused in about a second instead
of exhausting the machine:

* a file read by :func:`load_yaml_file` must be a regular file (checked with ``os.stat``
  before it is opened, so ``/dev/zero`` or a FIFO is refused) of at most
  :data:`MAX_YAML_BYTES` bytes (1 MB; the largest shipped file has 1.3 kB);
* a document has at most :data:`MAX_YAML_NODES` nodes (20,000), an alias counting as every
  node it repeats, so anchors cannot expand into a huge value ("billion laughs"); at most
  :data:`MAX_YAML_ALIASES` aliases (1,000); collections nest at most :data:`MAX_YAML_DEPTH`
  levels (64).

Messages never quote the content of the file beyond a short, capped excerpt
(:func:`short_repr`): a file that is not a ballplate config (say ``/etc/shadow``) is reported
by line and column only.

Public API
----------
YamlLoader
    The safe PyYAML loader with these rules.
load_yaml(text)
    Parse a YAML document.
load_yaml_file(path, source)
    Read a config or study file within the limits and parse it; ``ConfigError`` otherwise.
parse_value(text)
    Parse one value (a scalar or a flow collection); ``ValueError`` with a one-line message.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from ballplate_cli.config.errors import MAX_QUOTED, ConfigError, short_repr

__all__ = ["MAX_YAML_ALIASES", "MAX_YAML_BYTES", "MAX_YAML_DEPTH", "MAX_YAML_NODES",
           "YamlLoader", "load_yaml", "load_yaml_file", "parse_value", "short_repr",
           "yaml_error_message"]

#: Largest configuration or study file read [bytes] (the largest shipped one has 1.3 kB).
MAX_YAML_BYTES = 1_000_000
#: Most nodes of one YAML document, an alias counting as all the nodes it repeats.
MAX_YAML_NODES = 20_000
#: Most aliases (``*name``) in one YAML document.
MAX_YAML_ALIASES = 1_000
#: Deepest nesting of collections in one YAML document.
MAX_YAML_DEPTH = 64
class YamlLimitError(yaml.composer.ComposerError):
    """A document beyond :data:`MAX_YAML_NODES`, :data:`MAX_YAML_ALIASES` or :data:`MAX_YAML_DEPTH`."""

#: Implicit tags whose YAML 1.1 rules (PyYAML's default) are replaced by the YAML 1.2 core ones.
_REPLACED_TAGS = {"tag:yaml.org,2002:bool", "tag:yaml.org,2002:int", "tag:yaml.org,2002:float",
                  "tag:yaml.org,2002:timestamp"}


class YamlLoader(yaml.SafeLoader):
    """Safe YAML loader: YAML 1.2 core schema scalars, duplicate mapping keys rejected."""

    yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag not in _REPLACED_TAGS]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._bp_nodes = 0
        self._bp_aliases = 0
        self._bp_depth = 0

    def _bp_limit(self, what: str, mark: Any) -> None:
        raise YamlLimitError(None, None, f"the document is too large: {what}", mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        """Compose one node, counting nodes (an alias as the nodes it repeats) and depth."""
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            self._bp_aliases += 1
            if self._bp_aliases > MAX_YAML_ALIASES:
                self._bp_limit(f"more than {MAX_YAML_ALIASES} aliases", event.start_mark)
            target = self.anchors.get(event.anchor)
            self._bp_nodes += getattr(target, "_bp_size", 1)
            if self._bp_nodes > MAX_YAML_NODES:
                self._bp_limit(f"more than {MAX_YAML_NODES} values (an alias counts as every "
                               "value it repeats)", event.start_mark)
            return super().compose_node(parent, index)
        self._bp_nodes += 1
        if self._bp_nodes > MAX_YAML_NODES:
            self._bp_limit(f"more than {MAX_YAML_NODES} values", event.start_mark)
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            self._bp_depth += 1
            if self._bp_depth > MAX_YAML_DEPTH:
                self._bp_limit(f"lists or mappings nested more than {MAX_YAML_DEPTH} deep",
                               event.start_mark)
        start = self._bp_nodes - 1
        try:
            node = super().compose_node(parent, index)
        finally:
            if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                self._bp_depth -= 1
        node._bp_size = self._bp_nodes - start
        return node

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
                    f"found duplicate key {short_repr(key)}", key_node.start_mark)
            try:
                seen[key] = True
            except TypeError:
                pass
        return super().construct_mapping(node, deep=deep)


def _construct_int(loader: YamlLoader, node: yaml.ScalarNode) -> int:
    """A YAML 1.2 core integer: decimal (leading zeros allowed), ``0o`` octal or ``0x`` hex."""
    text = loader.construct_scalar(node)
    if len(text) > 100:  # no config number has 100 digits (and Python refuses 4300)
        raise YamlLimitError(None, None, f"an integer of {len(text)} digits is too long",
                             node.start_mark)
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
        message, _ = yaml_error_message(exc)
        raise ValueError(f"cannot parse {short_repr(text)} as a YAML value: {message}") from None


def yaml_error_message(exc: yaml.YAMLError) -> tuple[str, int | None]:
    """One line for a YAML error, naming the 1-based line and column; and that line.

    Only PyYAML's short description of the problem is used (capped), never the snippet of the
    offending line that ``str(exc)`` includes.
    """
    mark = getattr(exc, "problem_mark", None)
    context_mark = getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or "cannot be parsed"
    problem = " ".join(str(problem).split())
    if len(problem) > 4 * MAX_QUOTED:
        problem = problem[: 4 * MAX_QUOTED - 3] + "..."
    context = getattr(exc, "context", None)
    what = "YAML error" if isinstance(exc, YamlLimitError) else "YAML syntax error"
    mark = mark or context_mark
    if mark is None:
        return f"{what}: {problem}", None
    line = mark.line + 1
    msg = f"{what} at line {line}, column {mark.column + 1}: {problem}"
    if context and context_mark is not None and context_mark is not mark:
        msg += f" ({context} at line {context_mark.line + 1}, column {context_mark.column + 1})"
    return msg, line


def load_yaml_file(path: str | os.PathLike, source: str | None = None) -> Any:
    """Read and parse a configuration or study file within the limits of this module.

    Parameters
    ----------
    path : str or path-like
        The file.
    source : str, optional
        The name used in errors (default: ``str(path)``).

    Returns
    -------
    object
        The parsed document (``None`` for an empty one).

    Raises
    ------
    ConfigError
        Field ``<file>`` when the file is missing, not a regular file, larger than
        :data:`MAX_YAML_BYTES` or not UTF-8 text; field ``<yaml>`` for a syntax error or a
        document beyond the node, alias or depth limits (with the line and column).
    """
    source = str(path) if source is None else source
    p = Path(path)
    try:
        info = os.stat(p)
    except FileNotFoundError:
        raise ConfigError(source, "<file>", "no such file") from None
    except OSError as exc:
        raise ConfigError(source, "<file>", f"cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise ConfigError(source, "<file>", "is a directory, not a YAML file")
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(source, "<file>", "not a regular file (a device, FIFO or socket); "
                          "give a YAML file")
    if info.st_size > MAX_YAML_BYTES:
        raise ConfigError(source, "<file>", f"{info.st_size} bytes, more than the "
                          f"{MAX_YAML_BYTES} allowed for a YAML file")
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ConfigError(source, "<file>", "not a regular file; give a YAML file")
            data = fh.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise ConfigError(source, "<file>", f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_YAML_BYTES:
        raise ConfigError(source, "<file>", f"more than the {MAX_YAML_BYTES} bytes allowed "
                          "for a YAML file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(source, "<file>", f"not UTF-8 text (byte {exc.start + 1} of the "
                          f"file: {exc.reason})") from None
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        message, line = yaml_error_message(exc)
        raise ConfigError(source, "<yaml>", message, line=line) from None
    except RecursionError:  # a guard behind MAX_YAML_DEPTH
        raise ConfigError(source, "<yaml>", "YAML error: nested too deeply") from None
