"""The study's sections as typed objects: what each needs, and the results other sections read.

A :class:`Section` names its group (``paper`` or ``robustness``), the
function that computes it and the sections it needs (``--only`` runs those
first).  Every section returns a :class:`SectionResult` with ``to_dict()``
(its part of ``results.json``).  The results that other sections read are
typed: :class:`SynthesisResult` (the robust gains), :class:`ScenarioSettingsResult`,
:class:`ScenariosResult` (metrics and what each controller ran with) and
:class:`SensitivityResult`; the others are :class:`JsonResult` payloads that
only the report reads.  :class:`Results` holds what has run so far and says
which section is missing when one is asked for.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Mapping

import numpy as np

__all__ = ["Section", "SectionResult", "JsonResult", "SynthesisResult", "ScenarioSettingsResult",
           "ScenariosResult", "SensitivityResult", "Results", "MissingSection"]


class MissingSection(KeyError):
    """A section asked for the result of one that has not run."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SectionResult:
    """A section's result: ``to_dict()`` is its part of ``results.json``; ``extra()`` adds top-level keys."""

    def to_dict(self) -> Any:
        raise NotImplementedError

    def extra(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class JsonResult(SectionResult):
    """A payload that no other section reads (the report reads it from ``results.json``)."""

    data: Any

    def to_dict(self) -> Any:
        return self.data


@dataclass(frozen=True)
class SynthesisResult(SectionResult):
    """``{plane: {"drake": design, "cvxpy": design, "paper": audit, ...}}`` of both planes."""

    planes: Mapping[str, Mapping[str, Any]]

    def gain(self, plane: str, stack: str = "drake") -> np.ndarray:
        """The robust gain K of ``plane`` designed on ``stack``."""
        try:
            return np.asarray(self.planes[plane][stack]["K"], dtype=float)
        except KeyError:
            raise MissingSection(f"synthesis has no {stack} design of the {plane} plane") from None

    def to_dict(self) -> dict:
        return dict(self.planes)


@dataclass(frozen=True)
class ScenarioSettingsResult(SectionResult):
    """``{scenario name: every field of the scenario}`` as defined."""

    scenarios: Mapping[str, Mapping[str, Any]]

    def to_dict(self) -> dict:
        return dict(self.scenarios)


@dataclass(frozen=True)
class ScenariosResult(SectionResult):
    """Figs. 5-9 under both conditions.

    Attributes
    ----------
    metrics : ``{condition: {scenario: {controller: metrics}}}`` (``results["scenarios"]``).
    controllers : ``{condition: {controller: {"gains", "outer_gains", "corrected_laws"}}}``
        (``results["controllers"]``).
    """

    metrics: Mapping[str, Mapping[str, Mapping[str, Any]]]
    controllers: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    @property
    def conditions(self) -> tuple[str, ...]:
        return tuple(self.metrics)

    def to_dict(self) -> dict:
        return dict(self.metrics)

    def extra(self) -> dict[str, Any]:
        return {"controllers": dict(self.controllers)}


@dataclass(frozen=True)
class SensitivityResult(SectionResult):
    """The verdict grid: ``{"grid": [...], "claims": {claim id: {subject: ...}}, ...}``."""

    data: Mapping[str, Any]

    def claim(self, claim_id: str) -> Mapping[str, Any]:
        """The sensitivity of one claim, per subject."""
        try:
            return self.data["claims"][claim_id]
        except KeyError:
            raise MissingSection(f"sensitivity has no claim {claim_id!r}") from None

    def to_dict(self) -> dict:
        return dict(self.data)


@dataclass(frozen=True)
class Section:
    """One step of the study.

    Parameters
    ----------
    name : key in ``results.json``.
    group : ``"paper"`` (reproduces the paper) or ``"robustness"`` (goes beyond it).
    run : ``run(config, results) -> SectionResult``.
    needs : the sections whose results ``run`` reads.
    """

    name: str
    group: str
    run: Callable[[Any, "Results"], SectionResult]
    needs: tuple[str, ...] = ()

    def __post_init__(self):
        if self.group not in ("paper", "robustness"):
            raise ValueError(f"Section.group must be 'paper' or 'robustness', got {self.group!r}")


class Results(Mapping[str, SectionResult]):
    """The results of the sections that have run, by name."""

    def __init__(self):
        self._results: dict[str, SectionResult] = {}

    def __getitem__(self, name: str) -> SectionResult:
        try:
            return self._results[name]
        except KeyError:
            raise MissingSection(f"section {name!r} has not run (ran: {sorted(self._results) or 'none'})") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._results)

    def __len__(self) -> int:
        return len(self._results)

    def add(self, name: str, result: SectionResult) -> None:
        if not isinstance(result, SectionResult):
            raise TypeError(f"section {name!r} returned {type(result).__name__}, not a SectionResult")
        self._results[name] = result

    def typed(self, name: str, kind: type) -> SectionResult:
        """The result of ``name``, checked to be a ``kind``."""
        result = self[name]
        if not isinstance(result, kind):
            raise TypeError(f"section {name!r} holds a {type(result).__name__}, expected {kind.__name__}")
        return result

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "Results":
        """Typed results from the layout of a ``results.json`` (e.g. one read from disk)."""
        results = cls()
        for name, value in data.items():
            if name in ("controllers", "environment"):
                continue
            if name == "synthesis":
                results.add(name, SynthesisResult(value))
            elif name == "scenario_settings":
                results.add(name, ScenarioSettingsResult(value))
            elif name == "scenarios":
                results.add(name, ScenariosResult(value, data.get("controllers", {})))
            elif name == "sensitivity":
                results.add(name, SensitivityResult(value))
            else:
                results.add(name, JsonResult(value))
        return results

    def as_json(self) -> dict[str, Any]:
        """``{name: to_dict()}`` plus each result's extra top-level keys (the layout of ``results.json``)."""
        data: dict[str, Any] = {}
        for name, result in self._results.items():
            data[name] = result.to_dict()
            data.update(result.extra())
        return data
