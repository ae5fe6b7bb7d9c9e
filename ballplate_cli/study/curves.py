"""Names and display order of rose curves and controllers (thesis Chapter 4, Appendix A)."""

from __future__ import annotations

import math
import re
import unicodedata

__all__ = ["ROSE_NAMES", "curve_name", "curve_rank", "kind_rank", "slugify"]

#: Names the thesis gives the rose curves, by (n, d) in lowest terms.
ROSE_NAMES = {
    (2, 1): "Quadrifolium",
    (1, 2): "Dürer folium",
    (3, 1): "Trifolium",
    (1, 1): "Circle",
    (1, 3): "Limaçon trisectrix",
}


def slugify(text: str) -> str:
    """ASCII file-name slug: 'Dürer folium' -> 'durer_folium'."""
    s = unicodedata.normalize("NFKD", str(text)).encode("ascii", "ignore").decode("ascii")
    s = re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_").lower()
    return s or "curve"


def curve_name(n: int, d: int) -> str:
    """The thesis's name of the rose (n, d), or 'rose n=.. d=..'."""
    g = math.gcd(int(n), int(d)) or 1
    return ROSE_NAMES.get((int(n) // g, int(d) // g), f"Rose n={int(n)} d={int(d)}")


_CURVE_ORDER = list(ROSE_NAMES)


def curve_rank(n: int, d: int) -> tuple:
    """Sort key of a rose (n, d): the thesis's named curves first, in Chapter 4 order."""
    g = math.gcd(int(n), int(d)) or 1
    key = (int(n) // g, int(d) // g)
    return (_CURVE_ORDER.index(key) if key in _CURVE_ORDER else len(_CURVE_ORDER), int(n), int(d))


def kind_rank(kind: str) -> tuple:
    """Sort key of a controller kind: the thesis's controllers in registration order (integral,
    sliding_mode, feedforward, feedforward_off), then the rest by name."""
    from ballplate_cli.control import registry

    order = registry.thesis_kinds()
    return (order.index(kind) if kind in order else len(order), str(kind))

