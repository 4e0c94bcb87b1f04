"""Which rows of a sweep the paper's claims are about (:class:`Roles`), from its spec's ``claims:`` section.

The claims (:mod:`.claims`), the dose-response pair (:mod:`.shift`), the reference of the ratio columns and
the ablation table (:mod:`.tables`) take the roles as data and never look at a row's name: a method under
test can take any role under any label::

    claims: {flagship: mine, reference: spirl, ablations: {residual: mine-no-residual, prior: mine-no-prior}}

A spec without a ``claims:`` section gets :func:`default_roles`: each role is the row run with the base
method :data:`DEFAULT_ROLES` gives it (the row labelled with that method's name if there is one, else the
first such row). That table is the only place in the analysis that names methods. A spec with the section
has exactly the roles it names: a role it leaves out (or sets to null) is absent, and its claims are not
written. A named label must be a row of ``methods``, and one row takes one role at most;
:func:`check_roles` says so in one line (the spec's schema, :mod:`reskill_bench.sweep.spec`, calls it too).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from reskill_bench.errors import close_matches

#: the roles the claims know, and where each is written in a ``claims:`` section
ROLE_KEYS = {"flagship": "flagship", "reference": "reference", "residual": "ablations.residual",
             "prior": "ablations.prior"}
ABLATIONS = ("residual", "prior")
#: the roles of a spec without a ``claims:`` section: role -> the base method of its row
DEFAULT_ROLES = {"flagship": "reskill", "reference": "spirl", "residual": "reskill-no-residual",
                 "prior": "reskill-no-prior"}


@dataclass(frozen=True)
class Roles:
    """Row labels by role; None where the sweep has no row in that role.

    ``flagship``: the configuration the claims are about; ``reference``: what its steps to a success level
    are compared with (and the default reference of the ratio columns); ``residual`` and ``prior``: the
    flagship without its residual policy and without its skill prior."""

    flagship: str | None = None
    reference: str | None = None
    residual: str | None = None
    prior: str | None = None

    def named(self) -> dict[str, str]:
        """role -> row label, for the roles the sweep fills, in :data:`ROLE_KEYS` order."""
        return {role: getattr(self, role) for role in ROLE_KEYS if getattr(self, role) is not None}

    def relabel(self, labels: Mapping[str, str]) -> Roles:
        """The same roles with every row renamed by ``labels`` (a merged report's suffixed labels)."""
        return Roles(**{role: labels.get(label, label) for role, label in self.named().items()})


def default_roles(methods: Mapping[str, str]) -> Roles:
    """The roles from the rows' base methods (``methods``: row label -> base method) by :data:`DEFAULT_ROLES`."""
    found = {}
    for role, base in DEFAULT_ROLES.items():
        rows = [label for label, b in methods.items() if b == base]
        if rows:
            found[role] = base if base in rows else rows[0]
    return Roles(**found)


def check_roles(named: Mapping[str, str], labels: Mapping[str, Any] | list[str]) -> None:
    """A ValueError (one line) unless every label ``named`` gives (role -> label) is a row of ``labels`` and
    no row takes two roles."""
    rows = list(labels)
    seen: dict[str, str] = {}
    for role, label in named.items():
        where = ROLE_KEYS[role]
        if label not in rows:
            hint = close_matches(str(label), rows)
            raise ValueError(f"{where} {label!r} is not a row of methods"
                             + (f"; did you mean {', '.join(map(repr, hint))}?" if hint else "")
                             + f" (rows: {', '.join(rows)})")
        if label in seen:
            raise ValueError(f"{where} {label!r} is also {seen[label]}: a row takes one role at most")
        seen[label] = where


def _section(raw: Any, where: str, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: a mapping of {', '.join(keys)}, got {type(raw).__name__} {raw!r}"[:200])
    unknown = [k for k in raw if k not in keys]
    if unknown:
        hint = close_matches(str(unknown[0]), list(keys))
        raise ValueError(f"unknown key '{where}.{unknown[0]}'"
                         + (f"; did you mean {', '.join(map(repr, hint))}?" if hint else "")
                         + f" (allowed: {', '.join(sorted(keys))})")
    return raw


def parse_roles(raw: Any, labels: Mapping[str, Any] | list[str]) -> Roles:
    """The roles of a ``claims:`` section as a results directory's ``sweep.yaml`` holds it (null: absent
    roles); a ValueError (one line) for an unknown key, a value that is not a label, or a label that is not a
    row (:func:`check_roles`)."""
    top = _section(raw, "claims", ("flagship", "reference", "ablations"))
    ablations = _section(top.get("ablations") or {}, "claims.ablations", ABLATIONS)
    named = {}
    for role, where in ROLE_KEYS.items():
        value = ablations.get(role) if role in ABLATIONS else top.get(role)
        if value is None:
            continue
        if not isinstance(value, str):
            raise ValueError(f"claims.{where}: a row label of methods, got {type(value).__name__} {value!r}"[:200])
        named[role] = value
    try:
        check_roles(named, labels)
    except ValueError as exc:
        raise ValueError(f"claims: {exc}") from None
    return Roles(**named)


def merge_roles(roles: list[Roles]) -> Roles:
    """One set of roles for several directories (already relabelled): each role from the first directory,
    in the order given, that fills it."""
    found: dict[str, str] = {}
    for r in roles:
        for role, label in r.named().items():
            found.setdefault(role, label)
    return Roles(**found)


__all__ = ["ABLATIONS", "DEFAULT_ROLES", "ROLE_KEYS", "Roles", "check_roles", "default_roles", "merge_roles",
           "parse_roles"]
