"""Run configuration: TOML files, `--set section.key=value` overrides and validation, all
driven by the parameter declarations (:mod:`fdem.config.params`).

A configuration is a nested dict; its schema (a :class:`~fdem.config.params.Schema`) gives the
defaults. A key that is not declared is an error (a typo must not be silently ignored); values
are converted to the declared type and checked before anything is computed, so bad input stops
with one message naming the key.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from fdem.config.params import NamedTable, Param, Schema, Section
from fdem.errors import ConfigError


def load(schema: Schema, path: str | Path | None = None, overrides: list[str] | None = None,
         seed: int | None = None) -> dict:
    """Defaults of `schema`, updated by a TOML file, then by `--set` overrides, validated."""
    cfg = schema.defaults()
    if path:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file not found: {p}")
        try:
            user = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{p}: not valid TOML: {e}") from None
        merge(schema, cfg, user)
    for item in overrides or []:
        key, value = parse_set(item)
        nested: dict[str, Any] = {}
        node = nested
        parts = key.split(".")
        for k in parts[:-1]:
            node = node.setdefault(k, {})
        node[parts[-1]] = value
        merge(schema, cfg, nested)
    if seed is not None:
        if "run" not in cfg:
            raise ConfigError("--seed: this command has no run.seed")
        cfg["run"]["seed"] = seed
    validate(schema, cfg)
    return cfg


def parse_set(item: str) -> tuple[str, Any]:
    if "=" not in item:
        raise ConfigError(f"--set expects section.key=value, got {item!r}")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set: bad key {key!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word is a string: --set material.law=svk
    return key, value


def merge(schema: Schema, cfg: dict, user: dict) -> None:
    """Merges the user's values into cfg (in place), converting them to the declared types."""
    _merge_table(cfg, user, schema.sections, ())


def _merge_table(cfg: dict, user: dict, decl: dict, path: tuple) -> None:
    for key, value in user.items():
        where = ".".join(path + (key,))
        if key not in decl:
            known = ", ".join(sorted(decl)) if decl else "(none)"
            raise ConfigError(f"unknown config key '{where}' (known here: {known})")
        d = decl[key]
        if isinstance(d, NamedTable):
            if not isinstance(value, dict):
                raise ConfigError(f"{where} must be a table of named entries")
            for name, entry in value.items():
                if not isinstance(entry, dict):
                    raise ConfigError(f"{where}.{name} must be a table")
                target = cfg[key].setdefault(name, d.entry.defaults())
                _merge_table(target, entry, d.entry.params, path + (key, name))
        elif isinstance(d, Section):
            if not isinstance(value, dict):
                raise ConfigError(f"{where} must be a table")
            _merge_table(cfg[key], value, d.params, path + (key,))
        else:
            cfg[key] = d.coerce(where, value)


def validate(schema: Schema, cfg: dict) -> None:
    """Every parameter's check, then the sections' cross-parameter checks (ConfigError naming the key)."""
    for name, decl in schema.sections.items():
        if name not in cfg:
            continue
        if isinstance(decl, NamedTable):
            for entry, values in cfg[name].items():
                _validate_section(decl.entry, values, cfg, f"{name}.{entry}")
        else:
            _validate_section(decl, cfg[name], cfg, name)


def _validate_section(sec: Section, values: dict, cfg: dict, where: str) -> None:
    for key, p in sec.params.items():
        if isinstance(p, Section):
            _validate_section(p, values[key], cfg, f"{where}.{key}")
        elif isinstance(p, Param):
            p.validate(f"{where}.{key}", values[key])
    if sec.validate is not None:
        sec.validate(values, cfg)


def dumps(cfg: dict) -> str:
    """The resolved configuration as TOML (infinite values written as TOML inf)."""
    return tomli_w.dumps(cfg)


def differing_keys(old_toml: str, new_toml: str, ignore=frozenset(), defaults: dict | None = None) -> list[str]:
    """Dotted keys whose values differ between two configurations written by dumps(); a key in
    `ignore` (a tuple of names, e.g. ("run", "threads")) or under an ignored section (("shear",))
    is not compared. With `defaults` (a schema's nested defaults), a key missing on one side (a
    parameter added since the other was written) counts as its default there."""
    old, new = _flatten(tomllib.loads(old_toml)), _flatten(tomllib.loads(new_toml))
    dflt = _flatten(defaults) if defaults else {}
    keys = {k for k in set(old) | set(new) if not any(k[:len(i)] == i for i in ignore)}
    return sorted(".".join(k) for k in keys if old.get(k, dflt.get(k, "<missing>")) != new.get(k, dflt.get(k, "<missing>")))


def _flatten(d: dict, prefix: tuple = ()) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, prefix + (k,)))
        else:
            out[prefix + (k,)] = v
    return out


def copy_config(cfg: dict) -> dict:
    return copy.deepcopy(cfg)
