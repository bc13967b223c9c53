"""Parameters declared once, next to the physics that uses them (the idea of Akantu's
``registerParam``): a :class:`Param` carries its default, unit, meaning, admissible range and
the source of the default; a :class:`Section` groups the parameters of one physics (a config
table such as ``[cohesive]``); a :class:`Schema` is the set of sections of one command.

The loader (:mod:`fdem.config.loader`) takes its defaults, types and checks from these
declarations, and ``docs/parameters.md`` is generated from them (:func:`markdown`), so a default
is typed in one place only.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from fdem.errors import ConfigError

# A check returns None if the value is admissible, else the reason ("must be > 0").
Check = Callable[[Any], "str | None"]


def positive(v) -> str | None:
    return None if math.isfinite(v) and v > 0 else "must be positive and finite"


def nonnegative(v) -> str | None:
    return None if math.isfinite(v) and v >= 0 else "must be >= 0 and finite"


def finite(v) -> str | None:
    if isinstance(v, list):
        return None if all(math.isfinite(x) for x in v) else "must contain finite numbers"
    return None if math.isfinite(v) else "must be finite"


def interval(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> Check:
    """lo <= v <= hi, each bound open or closed."""
    text = f"must lie in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def check(v):
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
        return None if ok else text

    check.text = text
    return check


def one_of(*choices) -> Check:
    names = [repr(c) if isinstance(c, str) else str(c) for c in choices]
    text = ("must be " + " or ".join(names) if len(names) <= 2
            else "must be one of " + ", ".join(c if isinstance(c, str) else str(c) for c in choices))

    def check(v):
        return None if v in choices else text

    check.text = text
    return check


def at_least(n: int) -> Check:
    def check(v):
        return None if v >= n else f"must be >= {n}"

    check.text = f">= {n}"
    return check


@dataclass(frozen=True)
class Param:
    """One configuration value.

    default  the value when the config does not set it (its type is the parameter's type:
             bool, int, float, str, or a list of floats: of fixed length unless any_length)
    unit     SI unit ("m", "Pa", "J/m^2", "-" for dimensionless)
    doc      what it is, in one sentence (what 0 or a special value means)
    check    admissible values (None: any value of the type)
    source   where the default comes from (paper section, reference, measurement, choice)
    also     other accepted values of another type (a numeric parameter that also takes a word)
    """
    default: Any
    unit: str = "-"
    doc: str = ""
    check: Check | None = None
    source: str = ""
    also: tuple = ()
    any_length: bool = False

    def coerce(self, where: str, value: Any) -> Any:
        """The value converted to the parameter's type; ConfigError naming `where` if it cannot."""
        if value in self.also and isinstance(value, str):
            return value
        d = self.default
        if isinstance(d, str) and self.also and not isinstance(value, str):  # a word-valued default, numbers allowed
            return _coerce(where, 0.0, value)
        if isinstance(d, list) and self.any_length and isinstance(value, list):
            d = [0.0] * len(value)
        return _coerce(where, d, value)

    def validate(self, where: str, value: Any) -> None:
        if self.check is None or (isinstance(value, str) and value in self.also):
            return
        why = self.check(value)
        if why:
            raise ConfigError(f"{where} {why}, got {value!r}")


def _coerce(where: str, default: Any, value: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        value = float(value)
        if math.isnan(value):
            raise ConfigError(f"{where} must be a finite number, got nan")
        return value
    if isinstance(default, list):
        if not isinstance(value, list) or len(value) != len(default):
            raise ConfigError(f"{where} must be a list of {len(default)} numbers, got {value!r}")
        out = [_coerce(f"{where}[{i}]", float(d), v) for i, (d, v) in enumerate(zip(default, value))]
        if not all(math.isfinite(v) for v in out):
            raise ConfigError(f"{where} must contain finite numbers, got {value!r}")
        return out
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    raise ConfigError(f"{where}: unsupported value {value!r}")


@dataclass(frozen=True)
class Section:
    """The parameters of one config table, e.g. ``[cohesive]``.

    params    name -> Param, or a nested Section (a sub-table such as contact.friction)
    doc       one line on the physics the section configures, and the module that uses it
    validate  optional cross-parameter check fn(section_values, whole_config), raising
              ConfigError (e.g. the cohesion must exceed f_t tan(phi_i))
    """
    params: dict
    doc: str = ""
    validate: Callable[[dict, dict], None] | None = None
    notes: dict = field(default_factory=dict)  # name -> why a default differs from its base (see with_defaults)

    def defaults(self) -> dict:
        return {k: (p.defaults() if isinstance(p, (Section, NamedTable)) else copy.deepcopy(p.default))
                for k, p in self.params.items()}

    def with_defaults(self, why: str = "", **values) -> "Section":
        """A copy with other defaults (an experiment's own values); `why` is their source."""
        params = dict(self.params)
        for k, v in values.items():
            if k not in params or not isinstance(params[k], Param):
                raise KeyError(f"{k} is not a parameter of this section")
            params[k] = replace(params[k], default=v)
        return replace(self, params=params, notes={**self.notes, **{k: why for k in values}})

    def without(self, *names: str) -> "Section":
        return replace(self, params={k: v for k, v in self.params.items() if k not in names})


@dataclass(frozen=True)
class NamedTable:
    """A table of user-named entries with one common schema, e.g. ``[platens.top]``,
    ``[boundary.bottom]``; `defaults` are the entries present without a config (name -> values)."""
    entry: Section
    doc: str = ""
    initial: dict = field(default_factory=dict)

    def defaults(self) -> dict:
        out = {}
        for name, values in self.initial.items():
            d = self.entry.defaults()
            d.update(copy.deepcopy(values))
            out[name] = d
        return out


@dataclass(frozen=True)
class Schema:
    """The sections of one command: name -> Section | NamedTable."""
    sections: dict

    def defaults(self) -> dict:
        return {k: s.defaults() for k, s in self.sections.items()}

    def replace(self, **sections) -> "Schema":
        """A schema with some sections replaced (or added); None drops a section."""
        out = dict(self.sections)
        for k, v in sections.items():
            if v is None:
                out.pop(k, None)
            else:
                out[k] = v
        return Schema(out)


# --- documentation ------------------------------------------------------------------------------

def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isinf(v):
            return "inf"
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, str):
        return f'"{v}"'
    return str(v)


def _range_text(p: Param) -> str:
    if p.check is None:
        return ""
    t = getattr(p.check, "text", None)
    if t:
        return t.replace("must lie in ", "").replace("must be one of ", "").replace("must be ", "")
    return {positive: "> 0", nonnegative: ">= 0", finite: "finite"}.get(p.check, "checked")


def section_rows(prefix: str, sec: Section, base: Section | None = None) -> list[str]:
    rows = []
    for name, p in sec.params.items():
        key = f"{prefix}.{name}"
        if isinstance(p, Section):
            rows += section_rows(key, p, base.params.get(name) if base else None)
            continue
        if isinstance(p, NamedTable):
            rows += section_rows(f"{key}.<name>", p.entry)
            continue
        default = _fmt(p.default)
        src = p.source
        if name in sec.notes:
            src = f"**{sec.notes[name]}**"
            if base and name in base.params:
                src += f" (base: {_fmt(base.params[name].default)}" + (f"; {p.source})" if p.source else ")")
        unit = p.unit if p.unit != "-" else ""
        rows.append(f"| `{key}` | {default} | {unit} | {_range_text(p)} | {p.doc} | {src} |")
    return rows


def markdown(title: str, schemas: dict[str, Schema], bases: dict[str, Section]) -> str:
    """The tables of docs/parameters.md: every section once (from `bases`, the declarations),
    then per command the defaults it changes."""
    head = "| key | default | unit | range | meaning | source |\n|---|---|---|---|---|---|"
    out = [f"# {title}", "",
           "Generated from the parameter declarations (`fdem.config.params`) by "
           "`python -m fdem.tools.param_docs`; do not edit by hand. SI units; a TOML file or "
           "`--set section.key=value` changes any of them.", ""]
    for name, sec in bases.items():
        entry = sec.entry if isinstance(sec, NamedTable) else sec
        prefix = f"{name}.<name>" if isinstance(sec, NamedTable) else name
        out += [f"## `[{name}]`", "", sec.doc, "", head] + section_rows(prefix, entry) + [""]
    for cmd, schema in schemas.items():
        changed = []
        for name, sec in schema.sections.items():
            base = bases.get(name)
            if not isinstance(sec, Section) or base is None or not isinstance(base, Section):
                if name not in bases and isinstance(sec, Section):
                    changed += section_rows(name, sec)
                continue
            rows = [r for r in section_rows(name, replace(sec, params={k: v for k, v in sec.params.items() if k in sec.notes}), base)]
            changed += rows
        if changed:
            out += [f"## `fdem {cmd}`: its own defaults", "", head] + changed + [""]
    return "\n".join(out).rstrip() + "\n"
