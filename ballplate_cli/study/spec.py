"""Study files (thesis Chapter 4 and Appendix A): the YAML format, loading and validation.

A *study* is a grid of simulations -- rose curves x controllers x periods T_r -- that share one
base configuration, plus what to make of the results: one normalized-LSED figure per curve
(Figs 4.1-4.3, A.1-A.4), optional setpoint-curve panels (Figs A.3a, A.4a), a summary table and a
check of the thesis's Chapter 4 claims against our numbers.

Study YAML format
-----------------
::

    name: chapter4                      # required; [A-Za-z0-9_.-]+, used for run names
    title: "Chapter 4: normalized LSED studies"   # optional (defaults to name)
    description: "..."                  # optional free text copied into the report
    base:                               # optional; a simulate config dict (same schema)
      plant: {model: coupled}
      setpoint: {kind: rose, r: 0.15}
      integrator: {dt: 0.002}
    periods: "3:10:0.25"                # required; see below
    controllers: [integral, sliding_mode, feedforward]   # required, non-empty, unique
    curves:                             # required, non-empty
      - {label: "Quadrifolium", n: 2, d: 1, figure: "Fig 4.1"}
      - {label: "Rose n=2 d=3", n: 2, d: 3, figure: "Fig A.3", setpoint_panel: true}
    setpoint_panels: false              # optional; true = a setpoint panel for every curve
    claims: true                        # optional (default true); evaluate Chapter 4 claims
    refine_edges: 0.02                  # optional [s]; resample between a curve/controller's
                                        # last unstable period and its stability edge
    run_timeout: 120                    # optional [s]; a run still running after this is
                                        # stopped and recorded as ``timeout``
    grid:                               # optional; extra sweep axes, dotted config field ->
      controller.sample_rate: [25, 50, 100]   # non-empty list of distinct scalar values
      seed: [0, 1, 2]

``grid`` adds sweep axes beyond curves x controllers x periods: the runs are the cartesian
product curves x controllers x periods x grid[field 1] x grid[field 2] x ... (the grid fields in
the order written). Each field is a dotted path into a simulate config (``seed``,
``sensors.position.noise``, ``controller.recovery``, ...); its values are scalars (numbers,
strings, true/false, null).

A study file is read like a config file and like ``--set``/``--grid`` values
(:mod:`ballplate_cli.config.values`): ``1e7`` is a number, ``yes``/``no`` are strings, a key
given twice is an error. A grid field may not be ``name``, ``controller.kind`` or a
``setpoint`` field (those are the study's own axes), and must not also be set in ``base``. Every
grid field becomes a ``runs.csv`` column and a grouping column of ``summary.csv``; the run name
gets ``-<field>_<value>`` per grid field. Without ``grid`` the runs (and their ids) are exactly
those of a study without the key.

``periods`` takes every form of :func:`ballplate_cli.sweep_engine.periods.parse_periods`:
``"start:stop"`` (step 0.25 s), ``"start:stop:step"`` (stop inclusive), a comma list ``"5,6"``,
a YAML list of numbers, or one number; all must be positive. They are sorted and duplicates
dropped. A curve's ``label`` defaults to the rose's name (Quadrifolium, Dürer folium, ...),
``figure`` is optional, ``setpoint_panel`` overrides the study-wide ``setpoint_panels``. Unknown
keys are errors (typos should not silently change a study). Every error is a
:class:`ValueError` naming the file and the field.

How a study becomes runs is :mod:`ballplate_cli.study.expansion`.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ballplate_cli.config.errors import (
    ConfigError,
    close_match,
    first_unknown_key,
    unknown_dotted_field,
    unknown_name,
)
from ballplate_cli.config.values import load_yaml_file
from ballplate_cli.study.curves import curve_name, slugify
from ballplate_cli.sweep_engine.grid import check_run_count
from ballplate_cli.sweep_engine.periods import parse_periods

__all__ = ["Curve", "Study", "load_study", "study_from_dict"]

_TOP_KEYS = {"name", "title", "description", "base", "periods", "controllers", "curves",
             "setpoint_panels", "claims", "refine_edges", "run_timeout", "grid"}
_CURVE_KEYS = {"label", "n", "d", "figure", "setpoint_panel"}
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
_KIND_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Curve:
    """One rose curve of a study."""

    label: str
    n: int
    d: int
    figure: str | None = None
    setpoint_panel: bool = False

    @property
    def slug(self) -> str:
        return slugify(self.label)


@dataclass
class Study:
    """A parsed study file (see the module docstring for the YAML format)."""

    name: str
    title: str
    base: dict
    periods: list[float]
    controllers: list[str]
    curves: list[Curve]
    claims: bool = True
    description: str = ""
    path: Path | None = None
    refine_edges: float | None = None
    run_timeout: float | None = None
    periods_spec: Any = None
    extra: dict = field(default_factory=dict)
    #: Extra sweep axes: dotted config field -> list of values (see the module docstring).
    grid: dict[str, list] = field(default_factory=dict)

    @property
    def r(self) -> float | None:
        sp = self.base.get("setpoint") if isinstance(self.base, dict) else None
        return sp.get("r") if isinstance(sp, dict) else None



def _err(src: str, fieldname: str, msg: str) -> ValueError:
    return ValueError(f"{src}: field '{fieldname}': {msg}")


def _controller_kinds() -> list[str]:
    from ballplate_cli.control import registry

    return list(registry.kinds())


def _check_base_keys(src: str, base: dict) -> None:
    """An unknown key anywhere in ``base`` (a simulate config) is an error naming ``base.*``."""
    from ballplate_cli.config.model import SimulationConfig

    found = first_unknown_key(base, SimulationConfig)
    if found is not None:
        path, allowed = found
        raise _err(src, ".".join(["base", *path]), unknown_name(path[-1], allowed))


def dotted_field_error(name: str) -> str | None:
    """Why the dotted name is not a config field (with "did you mean"), or ``None`` if it is.

    Used for ``grid`` axis names of study files and the ``--grid`` option of ``sweep``; fields
    inside free-form mappings (``sensors.position.noise``) are checked later, with the runs.
    """
    from ballplate_cli.config.model import SimulationConfig

    found = unknown_dotted_field(name, SimulationConfig)
    if found is None:
        return None
    i, allowed = found
    parts = name.split(".")
    section = ".".join(parts[:i])
    where = f" in {section}" if section else ""
    close = close_match(parts[i], allowed)
    return unknown_name(parts[i], allowed, what=f"config field{where}",
                        suggestion=".".join([*parts[:i], str(close)]))


def _int_field(src: str, fieldname: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or float(v) != int(v) or int(v) <= 0:
        raise _err(src, fieldname, f"must be a positive integer, got {v!r}")
    return int(v)


_GRID_FIELD_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.([A-Za-z_][A-Za-z0-9_]*|[0-9]+))*$")


def _grid_field(src: str, raw: Any, base: dict) -> dict[str, list]:
    """Validate the optional ``grid`` mapping (dotted field -> non-empty list of scalars)."""
    if raw is None:
        return {}
    if not isinstance(raw, dict) or not raw:
        raise _err(src, "grid", "must be a non-empty mapping of dotted config field -> list of "
                                f"values, got {raw!r}")
    out: dict[str, list] = {}
    for key, values in raw.items():
        f = f"grid.{key}"
        if not isinstance(key, str) or not _GRID_FIELD_RE.match(key):
            raise _err(src, f, "not a dotted config field name (e.g. controller.sample_rate)")
        if key in ("name", "controller.kind") or key == "setpoint" or key.startswith("setpoint."):
            raise _err(src, f, "name, controller.kind and setpoint fields are the study's own "
                               "axes (controllers, curves, periods), not grid fields")
        bad = dotted_field_error(key)
        if bad:
            raise _err(src, f, bad)
        node: Any = base
        parts, indexed = key.split("."), False
        for i, part in enumerate(parts):
            if part.isdigit():  # an element of a list the base sets (e.g. disturbances.0.time)
                where = "base." + ".".join(parts[:i])
                if not isinstance(node, list):
                    raise _err(src, f, f"{where} is not a list in this study; a list index "
                                       "varies an element of a list that base sets")
                if int(part) >= len(node):
                    raise _err(src, f, f"{where} has {len(node)} "
                                       f"entr{'y' if len(node) == 1 else 'ies'}; index {part} is "
                                       f"outside it (0..{len(node) - 1})")
                node, indexed = node[int(part)], True
            else:
                node = node.get(part) if isinstance(node, dict) else None
        if node is not None and not indexed:
            raise _err(src, f, "also set in base; set it in one place only")
        if not isinstance(values, list) or not values:
            raise _err(src, f, f"must be a non-empty list of values, got {values!r}")
        for j, v in enumerate(values):
            if v is not None and not isinstance(v, (bool, int, float, str)):
                raise _err(src, f"{f}[{j}]", f"must be a scalar (number, string, bool, null), got {v!r}")
        if len({repr(v) for v in values}) != len(values):
            raise _err(src, f, f"duplicate values in {values}")
        out[key] = list(values)
    return out


def load_study(path: str | Path) -> Study:
    """Read and validate a study YAML file; raise ValueError naming the file and field."""
    path = Path(path)
    src = str(path)
    try:
        raw = load_yaml_file(path, src)  # a regular file within the size and node limits
    except ConfigError as exc:
        what = "cannot read study file" if exc.field == "<file>" else "not valid YAML"
        raise ValueError(f"{src}: {what}: {exc.message}") from None
    study = study_from_dict(raw, source=src)
    study.path = path
    return study


def study_from_dict(raw: Any, *, source: str = "<study>") -> Study:
    """Validate a study mapping (the parsed YAML); see :func:`load_study`."""
    src = source
    if not isinstance(raw, dict):
        raise ValueError(f"{src}: a study file must be a mapping, got {type(raw).__name__}")
    unknown = [k for k in raw if k not in _TOP_KEYS]
    if unknown:
        raise _err(src, unknown[0], unknown_name(unknown[0], sorted(_TOP_KEYS)))

    name = raw.get("name")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise _err(src, "name", f"required, letters/digits/_.- only, got {name!r}")
    title = raw.get("title", name)
    if not isinstance(title, str):
        raise _err(src, "title", f"must be a string, got {title!r}")
    description = raw.get("description", "") or ""
    if not isinstance(description, str):
        raise _err(src, "description", "must be a string")

    base = raw.get("base", {}) or {}
    if not isinstance(base, dict):
        raise _err(src, "base", f"must be a mapping (a simulate config), got {type(base).__name__}")
    for sec in ("controller", "plant", "setpoint", "integrator"):
        if sec in base and base[sec] is not None and not isinstance(base[sec], dict):
            raise _err(src, f"base.{sec}", f"must be a mapping, got {base[sec]!r}")
    _check_base_keys(src, base)
    sp = base.get("setpoint") or {}
    if sp.get("kind", "rose") != "rose":
        raise _err(src, "base.setpoint.kind", f"an LSED study sweeps rose curves, got {sp['kind']!r}")
    if "r" in sp:
        r = sp["r"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (r > 0):
            raise _err(src, "base.setpoint.r", f"must be a positive number [m], got {r!r}")

    if raw.get("periods") is None:
        raise _err(src, "periods", 'required (e.g. "3:10:0.25" or [5, 6])')
    try:
        periods = sorted({round(v, 9) for v in parse_periods(raw["periods"])})
    except ValueError as exc:
        raise _err(src, "periods", str(exc)) from None

    ctrls = raw.get("controllers")
    if isinstance(ctrls, str):
        ctrls = [ctrls]
    if not isinstance(ctrls, list) or not ctrls:
        raise _err(src, "controllers", f"required non-empty list of controller kinds, got {ctrls!r}")
    kinds = _controller_kinds()
    for i, c in enumerate(ctrls):
        if not isinstance(c, str) or not _KIND_RE.match(c):
            raise _err(src, f"controllers[{i}]", f"not a controller kind: {c!r}")
        if c not in kinds:
            from ballplate_cli.control import registry

            raise _err(src, f"controllers[{i}]", unknown_name(c, kinds, f"controller kind {c!r}")
                       + registry.plugin_errors_text())
    if len(set(ctrls)) != len(ctrls):
        raise _err(src, "controllers", f"duplicate entries in {ctrls}")

    panels_all = raw.get("setpoint_panels", False)
    if not isinstance(panels_all, bool):
        raise _err(src, "setpoint_panels", f"must be true or false, got {panels_all!r}")
    claims = raw.get("claims", True)
    if not isinstance(claims, bool):
        raise _err(src, "claims", f"must be true or false, got {claims!r}")
    refine = raw.get("refine_edges")
    if refine is not None and (isinstance(refine, bool) or not isinstance(refine, (int, float))
                               or not 0 < refine < 1):
        raise _err(src, "refine_edges", f"must be a step in seconds, 0 < step < 1, or null; got {refine!r}")

    timeout = raw.get("run_timeout")
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, (int, float))
                                or not 0 < timeout < float("inf")):
        raise _err(src, "run_timeout", f"must be a positive number of seconds or null; got {timeout!r}")

    rc = raw.get("curves")
    if not isinstance(rc, list) or not rc:
        raise _err(src, "curves", "required non-empty list of {label, n, d[, figure]}")
    curves: list[Curve] = []
    seen: set[tuple[int, int]] = set()
    slugs: set[str] = set()
    for i, c in enumerate(rc):
        f = f"curves[{i}]"
        if not isinstance(c, dict):
            raise _err(src, f, f"must be a mapping with n and d, got {c!r}")
        unk = [k for k in c if k not in _CURVE_KEYS]
        if unk:
            raise _err(src, f"{f}.{unk[0]}", unknown_name(unk[0], sorted(_CURVE_KEYS)))
        for k in ("n", "d"):
            if k not in c:
                raise _err(src, f"{f}.{k}", "required")
        n = _int_field(src, f"{f}.n", c["n"])
        d = _int_field(src, f"{f}.d", c["d"])
        if (n, d) in seen:
            raise _err(src, f, f"duplicate curve n={n} d={d}")
        seen.add((n, d))
        label = c.get("label") or curve_name(n, d)
        if not isinstance(label, str):
            raise _err(src, f"{f}.label", f"must be a string, got {label!r}")
        fig = c.get("figure")
        if fig is not None and not isinstance(fig, str):
            raise _err(src, f"{f}.figure", f"must be a string, got {fig!r}")
        panel = c.get("setpoint_panel", panels_all)
        if not isinstance(panel, bool):
            raise _err(src, f"{f}.setpoint_panel", f"must be true or false, got {panel!r}")
        curve = Curve(label=label, n=n, d=d, figure=fig, setpoint_panel=panel)
        if curve.slug in slugs:
            raise _err(src, f"{f}.label", f"label {label!r} gives a file name used by another curve")
        slugs.add(curve.slug)
        curves.append(curve)

    grid = _grid_field(src, raw.get("grid"), base)
    try:  # sized before anything is expanded (study_configs builds one config per run)
        check_run_count([("curves", len(curves)), ("controllers", len(ctrls)),
                         ("periods", len(periods)), *((f, len(v)) for f, v in grid.items())])
    except ValueError as exc:
        raise _err(src, "grid" if grid else "periods", str(exc)) from None

    return Study(name=name, title=title, base=copy.deepcopy(base), periods=periods, grid=grid,
                 controllers=list(ctrls), curves=curves, claims=claims, description=description,
                 periods_spec=raw.get("periods"),
                 refine_edges=None if refine is None else float(refine),
                 run_timeout=None if timeout is None else float(timeout))

