"""A griffe extension for the API pages: Sphinx roles in docstrings as Markdown code.

The package's docstrings are numpydoc with Sphinx cross-reference roles
(``:func:`simulate```, ``:class:`~ballplate_cli.config.SimulationConfig```), which mkdocstrings
would print literally. Each role becomes inline code of its target, the last component only
when the target starts with ``~`` (as Sphinx shows it).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:data|mod|class|func|meth|attr|obj|exc|const):`(~?)([^`]+)`")


def rst_roles_to_markdown(text: str) -> str:
    """``:role:`~a.b.C``` -> ```C```, ``:role:`a.b.C``` -> ```a.b.C```."""
    return _ROLE.sub(lambda m: f"`{m.group(2).split('.')[-1] if m.group(1) else m.group(2)}`", text)


class RstRoles(griffe.Extension):
    """Rewrite the roles of every docstring griffe loads."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rst_roles_to_markdown(obj.docstring.value)
