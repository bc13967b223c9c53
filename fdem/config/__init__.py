"""Configuration: parameters declared next to their physics (:mod:`fdem.config.params`), and the
loader of TOML files and `--set` overrides (:mod:`fdem.config.loader`)."""

from fdem.config.loader import differing_keys, dumps, load, merge, parse_set, validate  # noqa: F401
from fdem.config.params import (NamedTable, Param, Schema, Section, at_least, finite, interval,  # noqa: F401
                                nonnegative, one_of, positive)
