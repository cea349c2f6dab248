"""The schema of a campaign file's ``[campaign]`` table, as validated records.

:class:`CampaignTable` is the table itself (``name``, ``scenario``, ``seed``,
``replicates`` / ``seeds``, ``controllers``, ``[campaign.run]``, ``[campaign.grid]``,
``[campaign.random]``); a grid axis given as a table is a :class:`GridTable`; each random
parameter is one of the :data:`DISTRIBUTIONS`. Every error is a
:class:`~slungload.params.ParameterError` naming the field (:func:`field_error`,
:func:`validate_table`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from slungload.params import Finite, ParameterError, Positive, Record, Vector3
from slungload.studies.campaign.controllers import controller_names

__all__ = ["DISTRIBUTIONS", "RUN_OPTIONS", "CampaignTable", "Choice", "GridTable", "Integers",
           "LogUniform", "Normal", "RunTable", "Uniform", "field_error", "validate_table"]

RUN_OPTIONS = ("duration_s", "feedforward_payload_kg")
"""run_scenario keywords a campaign may set (``[campaign.run]``) or vary (``run.<name>``);
``[campaign.run]`` also takes ``stop_at_final`` (default true: each run ends once its
indicators are final; false: every run goes to its end), which changes no result."""

_NAME_PATTERN = r"^[A-Za-z0-9_.\-]+$"


def field_error(path: str, value: Any, text: str) -> ParameterError:
    if isinstance(value, tuple):
        value = list(value)
    return ParameterError(f"{path} = {value!r}: {text}", [(path, f" = {value!r}: {text}")])


class _AxisOptions(Record):
    name: Annotated[str, Field(min_length=1, max_length=100)] | None = None
    direction: Vector3 | None = None

    @model_validator(mode="after")
    def _direction(self) -> _AxisOptions:
        if self.direction is not None and not any(self.direction):
            raise field_error("direction", self.direction, "must not be zero (it scales "
                              "the values into a vector)")  # fmt: skip
        return self


class _Interval(_AxisOptions):
    """A distribution on [low, high): high must be above low."""

    @model_validator(mode="after")
    def _order(self) -> _Interval:
        if not self.high > self.low:
            raise field_error("high", self.high, f"must be above low = {self.low!r}")
        return self


class Uniform(_Interval):
    """Uniform on [low, high)."""

    dist: Literal["uniform"]
    low: Finite
    high: Finite

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return rng.uniform(self.low, self.high, n).tolist()


class LogUniform(_Interval):
    """log-uniform on [low, high), 0 < low < high."""

    dist: Literal["loguniform"]
    low: Positive
    high: Positive

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return np.exp(rng.uniform(math.log(self.low), math.log(self.high), n)).tolist()


class Normal(_AxisOptions):
    """Normal(mean, std), optionally truncated to [low, high] by redrawing."""

    dist: Literal["normal"]
    mean: Finite
    std: Positive
    low: Finite | None = None
    high: Finite | None = None

    @model_validator(mode="after")
    def _bounds(self) -> Normal:
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        if not hi > lo:
            raise field_error("high", self.high, f"must be above low = {self.low!r}")
        # the truncation must keep a reasonable mass (redrawing must terminate)
        from math import erf, sqrt

        def cdf(x):
            return 0.5 * (1 + erf((x - self.mean) / (self.std * sqrt(2))))

        if cdf(hi) - cdf(lo) < 1e-3:
            raise field_error("low", self.low, f"[low, high] holds less than 0.1 % of "
                              f"Normal({self.mean!r}, {self.std!r})")  # fmt: skip
        return self

    def sample(self, rng: np.random.Generator, n: int) -> list:
        x = rng.normal(self.mean, self.std, n)
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        bad = (x < lo) | (x > hi)
        while bad.any():
            x[bad] = rng.normal(self.mean, self.std, int(bad.sum()))
            bad = (x < lo) | (x > hi)
        return x.tolist()


class Integers(_AxisOptions):
    """Uniform integers low..high, both included."""

    dist: Literal["integers"]
    low: int
    high: int

    @model_validator(mode="after")
    def _order(self) -> Integers:
        if not self.high >= self.low:
            raise field_error("high", self.high, f"must be >= low = {self.low!r}")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return [int(v) for v in rng.integers(self.low, self.high + 1, n)]


class Choice(_AxisOptions):
    """One of ``values``, equally likely."""

    dist: Literal["choice"]
    values: Annotated[tuple[Any, ...], Field(min_length=1)]

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return [self.values[int(i)] for i in rng.integers(0, len(self.values), n)]


DISTRIBUTIONS: dict[str, type[Record]] = {"uniform": Uniform, "loguniform": LogUniform,
                                          "normal": Normal, "integers": Integers,
                                          "choice": Choice}  # fmt: skip
"""The random-draw distributions by their ``dist`` name."""


class GridTable(_AxisOptions):
    values: Annotated[tuple[Any, ...], Field(min_length=1)]


class RunTable(Record):
    duration_s: Positive | None = None
    feedforward_payload_kg: Positive | None = None
    stop_at_final: bool | None = None


class _RandomTable(Record):
    draws: Annotated[int, Field(ge=1)]
    parameters: Annotated[dict[str, Any], Field(min_length=1)]


class CampaignTable(Record):
    name: Annotated[str, Field(min_length=1, max_length=100, pattern=_NAME_PATTERN)]
    description: str = ""
    scenario: Annotated[str, Field(min_length=1)] | None = None
    seed: Annotated[int, Field(ge=0)] = 0
    replicates: Annotated[int, Field(ge=1)] | None = None
    seeds: Annotated[tuple[Annotated[int, Field(ge=0)], ...], Field(min_length=1)] | None = None
    controllers: Annotated[tuple[str, ...], Field(min_length=1)] = ("scenario",)
    grid: dict[str, Any] = {}
    random: _RandomTable | None = None
    run: RunTable = RunTable()

    @model_validator(mode="after")
    def _check(self) -> CampaignTable:
        if self.replicates is not None and self.seeds is not None:
            raise field_error("seeds", self.seeds, "give replicates or seeds, not both")
        if self.seeds is not None and len(set(self.seeds)) != len(self.seeds):
            raise field_error("seeds", self.seeds, "seeds must be distinct")
        for k, name in enumerate(self.controllers):
            if name not in controller_names():
                raise field_error(f"controllers.{k}", name, "unknown controller (registered: "
                                  f"{', '.join(controller_names())})")  # fmt: skip
            if name in self.controllers[:k]:
                raise field_error(f"controllers.{k}", name, "listed twice")
        return self


def _prefixed(exc: ParameterError, prefix: str) -> ParameterError:
    """``exc`` with its field paths put under ``prefix``."""
    issues = [(f"{prefix}.{p}" if p else prefix, t) for p, t in exc.issues]
    return ParameterError("; ".join(f"{p}{t}" for p, t in issues), issues)


def validate_table(cls: type[Record], data: Any, prefix: str) -> Record:
    if not isinstance(data, Mapping):
        raise field_error(prefix, data, "must be a table")
    try:
        return cls(**data)
    except ParameterError as exc:
        raise _prefixed(exc, prefix) from None
