"""One record per requirement (:class:`Requirement`), and the answer's (:class:`Requirements`)."""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any, overload

from drake_collab.exceptions import DataFormatError
from drake_collab.requirements.order import LEVELS, REQUIREMENTS, level_of

__all__ = ["Requirement", "Requirements"]

# How the numbers read in a sentence: (scale from the unit, shown unit, digits).
_SHOWN = {"m": (100.0, " cm", 1), "deg": (1.0, "°", 1), "sigma": (1.0, " σ", 2),
          "x": (1.0, "×", 2), "frames": (1.0, " frames", 0)}  # fmt: skip


def _show(value: float, unit: str) -> str:
    scale, shown, digits = _SHOWN[unit]
    if math.isinf(value):
        return "∞"
    if unit == "frames":
        return f"{int(value)}{shown}"
    return f"{scale * value:.{digits}f}{shown}"


@dataclass(frozen=True)
class Requirement:
    """One requirement as the answer meets it (or not).

    Attributes:
        name: one of :data:`~drake_collab.requirements.REQUIREMENTS` (``"reach"``,
            ``"cell clearance"``, ...).
        required: the threshold, in ``unit`` (reach: every frame, the frame count).
        achieved: the answer's worst value, in ``unit`` (reach: frames reached;
            clearances: the smallest [m]; joint margin: the smallest [deg]; joint
            step: the largest [deg]; human comfort: the distance [σ]; timing: the
            slowdown needed [×]).
        unit: ``"frames"``, ``"m"``, ``"deg"``, ``"sigma"`` or ``"x"``.
        met: whether the answer meets it.
        frames: the frames where it is not met, worst first (empty when met).
        shortfall: how far from met, in ``unit`` (0 when met): reach, the frames
            missed; the others, the worst frame's distance from the threshold.
        excess: the sum over frames of how far each misses (reach: the position
            errors beyond the tolerance [m]): what orders two answers whose
            shortfalls are equal.
        measured: False where it cannot be measured (no cell, no collision
            geometry, a workspace model without components): then it counts as met.
        exists: whether the search found a placement that meets it together with
            every higher requirement (None: not searched for, because a higher
            requirement is unmet, or the search was not the constrained one).
        worst: what the worst frame misses by, in words (e.g. "6.8 mm, 14.0°").
    """

    name: str
    required: float
    achieved: float
    unit: str
    met: bool
    frames: tuple[int, ...] = ()
    shortfall: float = 0.0
    excess: float = 0.0
    measured: bool = True
    exists: bool | None = None
    worst: str = ""

    @property
    def level(self) -> int:
        """Its place in the order: 1 reach, 2 safety, 3 joints, 4 human, 5 timing."""
        return level_of(self.name)

    def describe(self) -> str:
        """One line: the name, what is required, what the answer achieves, where it misses."""
        if not self.measured:
            if self.worst.startswith("not required"):
                return f"{self.name}: {self.worst}"
            return f"{self.name}: not measured ({self.worst})"
        if self.unit == "frames":
            text = f"{self.name}: {int(self.achieved)}/{int(self.required)} frames reached"
        else:
            relation = {"deg": "≥", "m": "≥", "sigma": "≤", "x": "≤"}[self.unit]
            if self.name == "joint step":  # a largest step, not a smallest margin
                relation = "≤"
            text = (
                f"{self.name}: {_show(self.achieved, self.unit)} "
                f"(required {relation} {_show(self.required, self.unit)})"
            )
        if self.worst:
            inline = self.worst.startswith(("at ", "("))
            text += f" {self.worst}" if inline else f", worst {self.worst}"
        if self.met:
            return f"{text}: met"
        frames = ", ".join(str(f) for f in self.frames[:5]) + (
            ", …" if len(self.frames) > 5 else ""
        )
        if not self.frames:
            return f"{text}: NOT met"
        text += f": NOT met at {len(self.frames)} frame{'s' if len(self.frames) != 1 else ''}"
        return text + f" ({frames})"

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "required": _json_number(self.required),
            "achieved": _json_number(self.achieved),
            "unit": self.unit,
            "met": self.met,
            "frames": list(self.frames),
            "shortfall": _json_number(self.shortfall),
            "excess": _json_number(self.excess),
            "measured": self.measured,
            "exists": self.exists,
            "worst": self.worst,
        }

    @classmethod
    def from_json(cls, doc: object, *, path: str | os.PathLike[str] | None = None) -> Requirement:
        """A record :meth:`to_json` wrote; :class:`DataFormatError` naming what is wrong."""
        if not isinstance(doc, dict):
            raise DataFormatError("a requirement must be a JSON object", path=path)
        name = doc.get("name")
        if name not in dict(REQUIREMENTS):
            raise DataFormatError(f"unknown requirement {name!r}", path=path)
        where = f"requirement {name!r}"
        unit = doc.get("unit")
        if unit not in _SHOWN:
            raise DataFormatError(f"{where}: unknown unit {unit!r}", path=path)
        numbers = {}
        for key in ("required", "achieved", "shortfall", "excess"):
            value = doc.get(key, 0.0 if key == "excess" else None)
            if value in ("inf", "-inf", "nan"):
                value = float(value)
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise DataFormatError(f"{where}: '{key}' must be a number, got {value!r}",
                                      path=path)  # fmt: skip
            numbers[key] = float(value)
        flags = {}
        for key in ("met", "measured"):
            if not isinstance(doc.get(key), bool):
                raise DataFormatError(f"{where}: '{key}' must be true or false", path=path)
            flags[key] = bool(doc[key])
        exists = doc.get("exists")
        if exists is not None and not isinstance(exists, bool):
            raise DataFormatError(f"{where}: 'exists' must be true, false or null", path=path)
        frames = doc.get("frames")
        if not isinstance(frames, list) or not all(
            isinstance(f, int) and not isinstance(f, bool) and f >= 0 for f in frames
        ):
            raise DataFormatError(f"{where}: 'frames' must be a list of frame indices", path=path)
        worst = doc.get("worst", "")
        if not isinstance(worst, str):
            raise DataFormatError(f"{where}: 'worst' must be text", path=path)
        return cls(
            name=str(name),
            required=numbers["required"],
            achieved=numbers["achieved"],
            unit=str(unit),
            met=flags["met"],
            frames=tuple(frames),
            shortfall=numbers["shortfall"],
            excess=numbers["excess"],
            measured=flags["measured"],
            exists=exists,
            worst=worst,
        )


def _json_number(value: float) -> float | str:
    return value if math.isfinite(value) else str(value)


class Requirements(Sequence[Requirement]):
    """Every requirement, in the stated order (a typed, read-only sequence).

    ``requirements["reach"]`` is one record by name; :attr:`feasible` says whether
    all are met; :meth:`key` orders answers lexicographically.
    """

    def __init__(self, records: Sequence[Requirement]):
        order = [name for name, _ in REQUIREMENTS]
        records = sorted(records, key=lambda r: order.index(r.name))
        names = [r.name for r in records]
        if len(set(names)) != len(names):
            raise ValueError(f"a requirement is listed twice: {names}")
        self._records = tuple(records)

    @overload
    def __getitem__(self, index: int) -> Requirement: ...

    @overload
    def __getitem__(self, index: slice) -> Sequence[Requirement]: ...

    @overload
    def __getitem__(self, index: str) -> Requirement: ...

    def __getitem__(self, index: int | slice | str) -> Requirement | Sequence[Requirement]:
        if isinstance(index, str):
            for record in self._records:
                if record.name == index:
                    return record
            raise KeyError(index)
        return self._records[index]

    def __len__(self) -> int:
        return len(self._records)

    def __iter__(self) -> Iterator[Requirement]:
        return iter(self._records)

    def __repr__(self) -> str:
        return "Requirements(" + "; ".join(r.describe() for r in self._records) + ")"

    @property
    def feasible(self) -> bool:
        """Every requirement met."""
        return all(r.met for r in self._records)

    @property
    def unmet(self) -> list[Requirement]:
        """The requirements not met, in order."""
        return [r for r in self._records if not r.met]

    def level_met(self, level: int) -> bool:
        """Every requirement of ``level`` (1 … 5) met."""
        return all(r.met for r in self._records if r.level == level)

    @property
    def levels_met(self) -> int:
        """The longest prefix of the order met: 0 (reach unmet) … 5 (all met)."""
        count = 0
        for level in range(1, len(LEVELS) + 1):
            if not self.level_met(level):
                break
            count = level
        return count

    def shortfalls(self) -> tuple[float, ...]:
        """Per level, how far from met (0: met): reach in frames, safety in m (the worst
        of its three), joints in degrees, human in σ, timing in ×."""
        out = []
        for level in range(1, len(LEVELS) + 1):
            values = [r.shortfall for r in self._records if r.level == level and not r.met]
            out.append(max(values, default=0.0))
        return tuple(out)

    def key(self) -> tuple[float, ...]:
        """The lexicographic order of answers, smaller first: level by level, highest
        first, the shortfall then the excess (a level met is (0, 0))."""
        out: list[float] = []
        for level, shortfall in enumerate(self.shortfalls(), start=1):
            excess = sum(r.excess for r in self._records if r.level == level and not r.met)
            out += [shortfall, excess]
        return tuple(out)

    def with_exists(self, exists: dict[str, bool | None]) -> Requirements:
        """The same records with ``exists`` set for the named requirements."""
        return Requirements(
            [replace(r, exists=exists[r.name]) if r.name in exists else r for r in self._records]
        )

    def to_json(self) -> list[dict[str, Any]]:
        return [r.to_json() for r in self._records]

    @classmethod
    def from_json(cls, doc: object, *, path: str | os.PathLike[str] | None = None) -> Requirements:
        if not isinstance(doc, list):
            raise DataFormatError("'requirements' must be a list of records", path=path)
        try:
            return cls([Requirement.from_json(item, path=path) for item in doc])
        except ValueError as err:
            if isinstance(err, DataFormatError):
                raise
            raise DataFormatError(str(err), path=path) from err

    @classmethod
    def combined(cls, takes: Sequence[Requirements], names: Sequence[str]) -> Requirements:
        """Several takes' requirements as one: met where every take meets it, the worst
        take's numbers (named in ``worst``), frames of that take."""
        records = []
        for name, _ in REQUIREMENTS:
            per_take = [(t[name], label) for t, label in zip(takes, names, strict=True)
                        if any(r.name == name for r in t)]  # fmt: skip
            if not per_take:
                continue
            worst, label = max(per_take, key=lambda pair: (not pair[0].met, pair[0].shortfall))
            reach = name == "reach"
            records.append(
                replace(
                    worst,
                    required=sum(r.required for r, _ in per_take) if reach else worst.required,
                    achieved=sum(r.achieved for r, _ in per_take) if reach else worst.achieved,
                    shortfall=sum(r.shortfall for r, _ in per_take) if reach else worst.shortfall,
                    excess=sum(r.excess for r, _ in per_take),
                    met=all(r.met for r, _ in per_take),
                    measured=any(r.measured for r, _ in per_take),
                    worst=f"{label}: {worst.worst}" if worst.worst else label,
                )
            )
        return cls(records)
