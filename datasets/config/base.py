"""The base of every scenario model, and the helpers the sections share."""

from __future__ import annotations

import reprlib
import typing
from collections.abc import Iterable
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator

# Where the defaults come from, named in each field's ``json_schema_extra["source"]`` (``cite``)
# and printed by ``roverslam config dump --comments``. "The paper" is the seed paper,
# "Numerical Simulations for Planetary Rovers Safe Navigation and LIDAR Based Localization".
PAPER_TABLE_I = "paper Table I (ExoMars-class rover)"
PAPER_TABLE_II = "paper Table II (Martian soil simulants: Patel et al. 2010, Bauer et al. 2005)"
PAPER_SEC_III = "paper Sec. III (mission)"
PAPER_SEC_IV = "paper Sec. IV (sensors and initial covariance)"
OURS = "roverslam's choice, not in the paper"


def cite(source: str) -> dict[str, str]:
    """``json_schema_extra`` of a scenario field naming where its default comes from."""
    return {"source": source}


def field_source(model: type[BaseModel], name: str) -> str | None:
    """The ``source`` that field ``name`` of ``model`` cites (``cite``), or None."""
    extra = model.model_fields[name].json_schema_extra
    return extra.get("source") if isinstance(extra, dict) else None  # type: ignore[return-value]


def _allows_bool(tp: Any) -> bool:
    """Whether annotation ``tp`` names ``bool`` anywhere (``bool``, ``bool | None``, ...)."""
    if tp is bool:
        return True
    return any(_allows_bool(a) for a in typing.get_args(tp))


def _holds_bool(value: Any, depth: int = 0) -> bool:
    """Whether ``value`` is a bool or a list/tuple holding one (mappings are the nested
    models' to check)."""
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)) and depth < 4:
        return any(_holds_bool(v, depth + 1) for v in value)
    return False


class _Model(BaseModel):
    """Base of every scenario model: unknown keys are errors, and so is any float that is NaN
    or infinite (YAML's ``.nan``, ``.inf``, ``-.inf``), in plain, optional and tuple fields,
    and a boolean where a number belongs (pydantic would take ``true`` as 1)."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if field is not None and _holds_bool(value) and not _allows_bool(field.annotation):
            raise ValueError("expected a number, got a boolean (true/false)")
        return value


def canonical_name(name: str, known: Iterable[str]) -> str | None:
    """The entry of ``known`` that ``name`` spells, ignoring case (``os1-128`` -> ``OS1-128``):
    the exact spelling first, then the one entry equal under ``str.casefold``; ``None`` when
    there is none, or when two entries differ only in case and neither is spelled exactly."""
    known = tuple(known)
    if name in known:
        return name
    matches = [k for k in known if k.casefold() == name.casefold()]
    return matches[0] if len(matches) == 1 else None


def _bytes(n: float) -> str:
    """``n`` bytes in GiB, TiB, PiB or EiB, three significant figures."""
    for power, unit in ((4, "EiB"), (3, "PiB"), (2, "TiB")):
        if n >= 1024 ** (power + 2):
            return f"{n / 1024 ** (power + 2):.3g} {unit}"
    return f"{n / 1024**3:.3g} GiB"


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 40
_REPR.maxlist = _REPR.maxtuple = 4
_REPR.maxlevel = 2
