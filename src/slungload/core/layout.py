"""Named slices of a flat vector: the layout of a state, input, output or parameter vector.

A :class:`Layout` is an ordered list of (name, size) fields. It gives each field's slice,
packs a mapping of values into one float64 vector and splits a vector (NumPy or CasADi)
back into named pieces. The flight software's components and the closed-loop tick use it
for every vector they exchange, so that no code indexes a vector by hand.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["Layout"]


@dataclass(frozen=True)
class Layout:
    """Ordered named fields of a flat vector; ``fields`` is a tuple of (name, size)."""

    fields: tuple[tuple[str, int], ...] = ()

    def __post_init__(self) -> None:
        names = [n for n, _ in self.fields]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate field names in layout: {names}")
        for name, size in self.fields:
            if int(size) != size or size < 0:
                raise ValueError(f"field {name!r}: size {size!r} must be a whole number >= 0")

    @classmethod
    def of(cls, *fields: tuple[str, int]) -> Layout:
        return cls(tuple((str(n), int(s)) for n, s in fields))

    def __add__(self, other: Layout) -> Layout:
        return Layout(self.fields + other.fields)

    def prefixed(self, prefix: str) -> Layout:
        """The same layout with every name prefixed by ``prefix``."""
        return Layout(tuple((prefix + n, s) for n, s in self.fields))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.fields)

    @property
    def size(self) -> int:
        return sum(s for _, s in self.fields)

    @property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.fields:
            out[name] = slice(start, start + size)
            start += size
        return out

    def __getitem__(self, name: str) -> slice:
        try:
            return self.slices[name]
        except KeyError:
            raise KeyError(f"no field {name!r} in layout {self.names}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def width(self, name: str) -> int:
        return dict(self.fields)[name]

    def split(self, vector) -> dict:
        """{name: vector[slice]} for a NumPy array or a CasADi column."""
        return {name: vector[s] for name, s in self.slices.items()}

    def pack(self, values: Mapping[str, object], default: float | None = None) -> np.ndarray:
        """One float64 vector from ``values`` (every field, or ``default`` for the missing;
        empty fields may be left out)."""
        out = np.empty(self.size)
        for name, s in self.slices.items():
            if name in values:
                value = np.asarray(values[name], float).ravel()
            elif default is not None or s.stop == s.start:
                value = np.full(s.stop - s.start, default or 0.0)
            else:
                raise KeyError(f"no value for field {name!r} (layout {self.names})")
            if value.size != s.stop - s.start:
                raise ValueError(f"field {name!r}: {value.size} values for a field of "
                                 f"{s.stop - s.start}")  # fmt: skip
            out[s] = value
        unknown = set(values) - set(self.names)
        if unknown:
            raise KeyError(f"unknown fields {sorted(unknown)} (layout {self.names})")
        return out

    def element_names(self) -> tuple[str, ...]:
        """One name per entry: ``name`` for a scalar field, ``name[k]`` otherwise."""
        out: list[str] = []
        for name, size in self.fields:
            out += [name] if size == 1 else [f"{name}[{k}]" for k in range(size)]
        return tuple(out)


def concat(layouts: Iterable[Layout]) -> Layout:
    """The layouts one after the other."""
    fields: tuple[tuple[str, int], ...] = ()
    for layout in layouts:
        fields += layout.fields
    return Layout(fields)
