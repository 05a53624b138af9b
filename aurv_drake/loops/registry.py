"""The controller registry: every inner-loop controller the package flies, by name or by spec.

A controller is a :class:`Controller`: a name, a label, a way to build its
``factory(plane) -> System`` (the :data:`~aurv_drake.loops.diagrams.ControllerSpec` of the
Diagram builders), the settings it reads (gains, ANFSMC gains, the corrected laws' r_max), its
tunable parameters with bounds (for an equal-budget tuning) and what the Monte Carlo batches need
to know (whether its K can be a batch parameter, its rough cost per draw, whether the scenario
flies the corrected yaw law).  This module is the one place that knows the built-ins
(:data:`BUILTIN_NAMES`):

======================  ======================================================================
``proposed``            the paper's robust state feedback, eqs. (37), (50); default K: our LMI design
``paper_gain``          the same law with the gains printed in Section 5
``lqr``                 the same law with Drake's LQR on the nominal linearization
``proposed_corrected``  the corrected laws (:mod:`aurv_drake.model.corrected`), default K as ``proposed``
``anfsmc``              the ANFSMC baseline of [19] (:mod:`aurv_drake.model.anfsmc`)
``gains``               the state feedback with gains given by the caller (required)
``corrected``           the corrected laws with gains given by the caller (required)
======================  ======================================================================

The study (:mod:`study.paper.setups`) flies the first five with their tuned settings; the Monte Carlo
batches fly ``gains``, ``corrected`` and ``anfsmc`` with the settings of a set-up, so that the three
state feedbacks share one compiled loop.

Any other controller is named by a **spec**, ``package.module:callable`` or
``path/to/file.py:callable``: the callable is the factory ``plane -> System`` (or a mapping
``{plane: factory}``).  It may take keyword arguments, its tunable parameters, declared by an
attribute ``tunables = {"name": (low, high), ...}`` on the callable.  :func:`controller` returns
the :class:`Controller` of a name or a spec; a bad spec raises :class:`ControllerSpecError` with one
line naming what is missing.

Examples
--------
>>> controller("anfsmc").label
'ANFSMC'
>>> controller("no_such_controller")  # doctest: +IGNORE_EXCEPTION_DETAIL
Traceback (most recent call last):
ControllerSpecError: unknown controller 'no_such_controller': ...
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from aurv_drake.loops.diagrams import ControllerSpec, gain_controllers

__all__ = ["Tunable", "Controller", "ControllerSpecError", "BUILTIN_NAMES", "BUILTINS", "controller",
           "is_spec", "load_callable"]


class ControllerSpecError(ValueError):
    """A controller name or spec that cannot be resolved (the message says why, in one line)."""


@dataclass(frozen=True)
class Tunable:
    """A tunable parameter of a controller: a keyword argument of its factory, searched in [low, high].

    Parameters
    ----------
    name : the keyword.
    low, high : finite bounds, low < high.
    plane : the plane it belongs to (``"vertical"``, ``"horizontal"``) or None for both.
    unit : for tables.
    hand : the value of the first, hand-picked round (for the report; None: the box's geometric centre).
    after_outer : in a tuning's search vector after the outer gains (the corrected laws' r_max).
    """

    name: str
    low: float
    high: float
    plane: str | None = None
    unit: str = ""
    hand: float | None = None
    after_outer: bool = False

    def __post_init__(self):
        low, high = float(self.low), float(self.high)
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ControllerSpecError(f"tunable {self.name!r}: bounds must be finite with low < high, "
                                      f"got ({self.low!r}, {self.high!r})")
        if self.plane not in (None, "vertical", "horizontal"):
            raise ControllerSpecError(f"tunable {self.name!r}: plane must be 'vertical', 'horizontal' or None, "
                                      f"got {self.plane!r}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)


@dataclass(frozen=True)
class Controller:
    """One registered controller (module docstring).

    Attributes
    ----------
    name : registry name, or for an external controller a short name derived from its spec
        (``own.make`` for ``path/to/own.py:make``, ``package.module.make`` for ``package.module:make``).
    label : for legends and tables.
    spec : the text that resolves to it everywhere, also in another process (for a file: its absolute
        path); equal to ``name`` for the built-ins.
    reads : which settings of :meth:`factory` it uses, of ``("gains", "anfsmc", "max_yaw_rate")``.
    tunables : its tunable parameters (keyword arguments of an external factory).
    corrected_laws : the scenario flies the corrected yaw law (ψ̇_D feed-forward,
        :func:`aurv_drake.model.corrected.corrected_scenario`).
    batch_gains : its K may be a batch parameter of a Monte Carlo batch (one compiled loop for all draws'
        gains).
    designed : its K is our LMI design (:func:`aurv_drake.design.gains.robust_gain`) of its Q multipliers.
    cost_per_draw : rough CPU cost of one draw relative to the state feedback (orders batch tasks only).
    task_cost_ms : rough CPU cost of a Monte Carlo task on a 600 s mission, (fixed, per draw) [ms], for
        ordering tasks only: ANFSMC's 67-state loop ~7.6 s per batch plus 9.4 ms per draw, the state
        feedbacks ~0.7 s + 1.0 ms; an external controller counts as a state feedback.
    max_task_draws : at most this many draws of it in one Monte Carlo task (None: no cap); ANFSMC's is
        the in-machine batches' piece cap (``study.montecarlo.batches.MAX_PIECE_DRAWS``, tested): ANFSMC
        packed 2,000 draws in one task kept one worker busy 19 s while the other had finished
        everything else (the study's Monte Carlo: 26.0 s, against 24.0 s with tasks of 1,000).
    """

    name: str
    label: str
    build: Callable[..., ControllerSpec] = field(repr=False)
    spec: str = ""
    reads: tuple[str, ...] = ()
    tunables: tuple[Tunable, ...] = ()
    corrected_laws: bool = False
    batch_gains: bool = False
    designed: bool = False
    cost_per_draw: float = 1.0
    task_cost_ms: tuple[float, float] = (700.0, 1.0)
    max_task_draws: int | None = None

    def __post_init__(self):
        if not self.spec:
            object.__setattr__(self, "spec", self.name)

    @property
    def external(self) -> bool:
        """True for a controller named by a spec (not a built-in)."""
        return self.name not in BUILTIN_NAMES

    def tunables_of(self, plane: str) -> tuple[Tunable, ...]:
        """The tunables of ``plane`` (its own and those of both planes), in declaration order."""
        return tuple(t for t in self.tunables if t.plane in (None, plane))

    def factory(self, *, values: Mapping[str, object] | None = None, **settings) -> ControllerSpec:
        """The controller's ``factory(plane) -> System`` with these settings.

        Parameters
        ----------
        gains : ``{plane: K}`` of a state feedback (``(n,)``, or ``(n, batch)`` of which the first column
            is used; the batch engine sets the others as batch parameters).
        anfsmc : :class:`aurv_drake.model.anfsmc.AnfsmcGains` of ``"anfsmc"`` (None: its defaults).
        max_yaw_rate : r_max [rad/s] of ``"corrected"`` (None: no limit; not given: its default).
        values : the tunables' values: ``{tunable: value}`` (each applies to the planes that declare it)
            or ``{plane: {tunable: value}}``.  An external factory keeps its keyword defaults in a plane
            without values; a built-in given the values of one plane builds that plane only (asking it for
            the other raises), and takes all of a plane's tunables together (``proposed``: the Q
            multipliers of the plane, designed into K by :func:`aurv_drake.design.gains.robust_gain`).

        Settings the controller does not read raise, unless None.
        """
        unread = [name for name, value in settings.items() if value is not None and name not in self.reads]
        if unread:
            raise ControllerSpecError(f"controller {self.name!r} does not read {unread}; it reads {list(self.reads)}")
        return self.build(**{name: settings[name] for name in self.reads if name in settings},
                          values=self._per_plane(values or {}))

    def _per_plane(self, values: Mapping[str, object]) -> dict[str, dict[str, float]]:
        """``values`` as ``{plane: {tunable: value}}`` (planes without values left out), checked."""
        nested = bool(values) and all(isinstance(v, Mapping) for v in values.values())
        per_plane = {}
        for plane in ("vertical", "horizontal"):
            given = values.get(plane, {}) if nested else values
            known = {t.name for t in self.tunables_of(plane)}
            own = {k: float(v) for k, v in given.items() if k in known}
            if nested and set(given) - known:
                raise ControllerSpecError(f"controller {self.name!r} has no tunable {sorted(set(given) - known)[0]!r} "
                                          f"in the {plane} plane; it declares {sorted(known)}")
            if own:
                per_plane[plane] = own
        if not nested:
            every = {t.name for t in self.tunables}
            extra = sorted(set(values) - every)
            if extra:
                raise ControllerSpecError(f"controller {self.name!r} has no tunable {extra[0]!r}; "
                                          f"it declares {sorted(every)}")
        return per_plane

    def scenario(self, scenario):
        """``scenario`` as this controller flies it (the corrected laws switch on the ψ̇_D feed-forward)."""
        if self.corrected_laws:
            from aurv_drake.model.corrected import corrected_scenario

            return corrected_scenario(scenario)
        return scenario


# ---------------------------------------------------------------- built-ins
#: "Not given" for a setting whose None means something (the corrected laws' r_max: no limit).
_DEFAULT = object()


def _first_column(gains: Mapping[str, object]) -> dict[str, np.ndarray]:
    return {plane: (np.asarray(K, dtype=float)[:, 0] if np.ndim(K) == 2 else np.asarray(K, dtype=float))
            for plane, K in gains.items()}


def _designed(values: Mapping[str, Mapping[str, float]]) -> dict[str, np.ndarray]:
    """``{plane: K}``: the robust design with the Q multipliers ``q_<state>`` of each plane given."""
    from aurv_drake.design.gains import robust_gain
    from aurv_drake.model.controllers import PLANE_STATE_NAMES

    return {plane: robust_gain(plane, [own[f"q_{s}"] for s in PLANE_STATE_NAMES[plane]])
            for plane, own in values.items()}


def _gains_of(name: str, gains, values, default):
    if gains is not None and values:
        raise ControllerSpecError(f"controller {name!r}: give gains or tuned values, not both")
    if values:
        return _designed(values)
    if gains is None:
        if default is None:
            raise ControllerSpecError(f"controller {name!r} needs gains={{plane: K}}")
        gains = default()
    return _first_column(gains)


def _state_feedback(default: Callable[[], Mapping[str, object]] | None, name: str):
    def build(gains=None, values=None):
        return gain_controllers(_gains_of(name, gains, values, default))

    return build


def _proposed() -> dict:
    from aurv_drake.design.gains import proposed_gains

    return proposed_gains()


def _printed() -> dict:
    from aurv_drake.design.gains import paper_gains

    return paper_gains()


def _lqr() -> dict:
    from aurv_drake.design.gains import nominal_lqr_gain

    return {plane: nominal_lqr_gain(plane) for plane in ("vertical", "horizontal")}


def _corrected_laws(default: Callable[[], Mapping[str, object]] | None, name: str):
    def build(gains=None, max_yaw_rate=_DEFAULT, values=None):
        from aurv_drake.model.corrected import DEFAULT_MAX_YAW_RATE, corrected_controllers

        values = {plane: dict(own) for plane, own in (values or {}).items()}
        tuned_rate = values.get("horizontal", {}).pop("max_yaw_rate_rad_s", None)
        if tuned_rate is not None and max_yaw_rate is not _DEFAULT:
            raise ControllerSpecError(f"controller {name!r}: give max_yaw_rate or its tuned value, not both")
        rate = tuned_rate if tuned_rate is not None else (
            DEFAULT_MAX_YAW_RATE if max_yaw_rate is _DEFAULT else max_yaw_rate)
        return corrected_controllers(_gains_of(name, gains, {p: v for p, v in values.items() if v}, default),
                                     max_yaw_rate=rate)

    return build


def _anfsmc(anfsmc=None, values=None):
    from aurv_drake.model.anfsmc import anfsmc_controller_factory
    from aurv_drake.model.anfsmc_search import channel_from_values

    if anfsmc is not None and values:
        raise ControllerSpecError("controller 'anfsmc': give anfsmc gains or tuned values, not both")
    if not values:
        return anfsmc_controller_factory(anfsmc)
    # One channel per plane, each with the tuned gains of its plane (the other channel is not flown).
    factories = {plane: anfsmc_controller_factory(channel_from_values(plane, own)) for plane, own in values.items()}
    return factories if len(factories) > 1 else next(iter(factories.values()))


def _q_tunables() -> tuple[Tunable, ...]:
    from aurv_drake.model.controllers import PLANE_STATE_NAMES

    return tuple(Tunable(f"q_{state}", 1e-2, 1e2, plane, "× default Q", 1.0)
                 for plane, states in PLANE_STATE_NAMES.items() for state in states)


def _max_yaw_rate_tunable() -> Tunable:
    """r_max of the corrected laws: the yaw rates whose steady rudder is 10 % and 100 % of the travel."""
    from aurv_drake.model.controllers import FinLimits
    from aurv_drake.model.corrected import DEFAULT_MAX_YAW_RATE, yaw_rate_at_rudder_fraction

    travel = FinLimits().max_angle_rad
    return Tunable("max_yaw_rate_rad_s", yaw_rate_at_rudder_fraction(0.1, travel),
                   yaw_rate_at_rudder_fraction(1.0, travel), "horizontal", "rad/s", DEFAULT_MAX_YAW_RATE,
                   after_outer=True)


def _anfsmc_tunables() -> tuple[Tunable, ...]:
    from dataclasses import fields

    from aurv_drake.model.anfsmc import AnfsmcGains, ChannelGains
    from aurv_drake.model.anfsmc_search import SEARCH_BOX

    units = {f.name: f.metadata["unit"] for f in fields(ChannelGains)}
    units_of = {"vertical": dict(units, reference_limit="rad"), "horizontal": dict(units, reference_limit="rad/s")}
    tunables = []
    for plane, box in SEARCH_BOX.items():
        frozen = AnfsmcGains().pitch if plane == "vertical" else AnfsmcGains().yaw
        tunables += [Tunable(name, lo, hi, plane, units_of[plane][name],
                             float(np.clip(getattr(frozen, name), lo, hi))) for name, (lo, hi) in box.items()]
    return tuple(tunables)


#: The built-in controllers (module docstring), read-only.
BUILTINS: Mapping[str, Controller] = MappingProxyType({c.name: c for c in (
    Controller("proposed", "proposed (robust state feedback)", _state_feedback(_proposed, "proposed"),
               reads=("gains",), tunables=_q_tunables(), batch_gains=True, designed=True),
    Controller("paper_gain", "printed gain", _state_feedback(_printed, "paper_gain"), reads=("gains",),
               batch_gains=True),
    Controller("lqr", "nominal LQR", _state_feedback(_lqr, "lqr"), reads=("gains",), batch_gains=True),
    Controller("proposed_corrected", "corrected laws", _corrected_laws(_proposed, "proposed_corrected"),
               reads=("gains", "max_yaw_rate"), tunables=_q_tunables() + (_max_yaw_rate_tunable(),),
               corrected_laws=True, designed=True, cost_per_draw=1.5, task_cost_ms=(1000.0, 1.5)),
    Controller("anfsmc", "ANFSMC", _anfsmc, reads=("anfsmc",), tunables=_anfsmc_tunables(), cost_per_draw=12.0,
               task_cost_ms=(7600.0, 9.4), max_task_draws=1000),
    Controller("gains", "state feedback", _state_feedback(None, "gains"), reads=("gains",), batch_gains=True),
    Controller("corrected", "corrected laws", _corrected_laws(None, "corrected"), reads=("gains", "max_yaw_rate"),
               corrected_laws=True, cost_per_draw=1.5, task_cost_ms=(1000.0, 1.5)),
)})
#: Names of the built-ins.
BUILTIN_NAMES = tuple(BUILTINS)


# ---------------------------------------------------------------- external controllers
def is_spec(text: str) -> bool:
    """True if ``text`` has the form of an external spec (``module:callable`` or ``file.py:callable``)."""
    target, sep, attribute = str(text).rpartition(":")
    return bool(sep and target and attribute) and not target.endswith(("/", "\\"))


def _module_of_file(path: Path):
    name = "aurv_drake_user_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ControllerSpecError(f"controller file {str(path)!r} cannot be imported as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module       # pickling the factory's systems needs the module
    try:
        spec.loader.exec_module(module)
    except Exception as error:
        del sys.modules[name]
        raise ControllerSpecError(f"controller file {str(path)!r} failed to import: "
                                  f"{type(error).__name__}: {error}") from error
    return module


def _canonical(text: str) -> tuple[str, str, str, bool]:
    """``(canonical spec, short name, attribute, is_file)`` of a spec."""
    target, _, attribute = text.rpartition(":")
    is_file = target.endswith(".py") or "/" in target or "\\" in target
    if is_file:
        path = Path(target).expanduser().resolve()
        return f"{path}:{attribute}", f"{path.stem}.{attribute}", attribute, True
    return text, text.replace(":", "."), attribute, False


@functools.lru_cache(maxsize=64)
def load_callable(spec: str):
    """The object a spec names: ``package.module:callable`` or ``path/to/file.py:callable``.

    Raises
    ------
    ControllerSpecError
        No such module or file, an import error, or no such attribute (one line each).
    """
    if not is_spec(spec):
        raise ControllerSpecError(f"controller spec {spec!r} must be 'package.module:callable' or "
                                  "'path/to/file.py:callable'")
    canonical, _, attribute, is_file = _canonical(spec)
    target = canonical.rpartition(":")[0]
    if is_file:
        path = Path(target)
        if not path.is_file():
            raise ControllerSpecError(f"controller spec {spec!r}: no file {target}")
        module = _module_of_file(path)
    else:
        try:
            module = importlib.import_module(target)
        except ModuleNotFoundError as error:
            raise ControllerSpecError(f"controller spec {spec!r}: module not found ({error.name})") from None
        except Exception as error:
            raise ControllerSpecError(f"controller spec {spec!r}: module {target!r} failed to import: "
                                      f"{type(error).__name__}: {error}") from error
    obj = module
    for part in attribute.split("."):
        if not hasattr(obj, part):
            available = sorted(n for n in dir(module) if not n.startswith("_") and callable(getattr(module, n)))
            raise ControllerSpecError(f"controller spec {spec!r}: {target!r} has no callable {attribute!r}"
                                      f" (callables there: {', '.join(available[:12]) or 'none'})")
        obj = getattr(obj, part)
    if not callable(obj) and not isinstance(obj, Mapping):
        raise ControllerSpecError(f"controller spec {spec!r}: {attribute!r} is a {type(obj).__name__}, "
                                  "not a factory plane -> System or a mapping {plane: factory}")
    return obj


def _tunables_of(obj, spec: str) -> tuple[Tunable, ...]:
    declared = getattr(obj, "tunables", None) or {}
    if not isinstance(declared, Mapping):
        raise ControllerSpecError(f"controller spec {spec!r}: 'tunables' must be a mapping "
                                  "{name: (low, high)} or {name: (low, high, plane)}")
    tunables = []
    for name, bounds in declared.items():
        try:
            tunables.append(Tunable(str(name), *bounds))
        except TypeError:
            raise ControllerSpecError(f"controller spec {spec!r}: tunable {name!r} must be (low, high) or "
                                      f"(low, high, plane), got {bounds!r}") from None
    return tuple(tunables)


@functools.lru_cache(maxsize=64)
def _external(spec: str) -> Controller:
    """The :class:`Controller` of an external spec (cached: the batch engine asks for it per piece)."""
    obj = load_callable(spec)
    canonical, short, _, _ = _canonical(spec)
    tunables = _tunables_of(obj, spec)

    def build(values=None):
        if not values:
            return obj

        def of(plane):
            factory = obj[plane] if isinstance(obj, Mapping) else obj
            return functools.partial(factory, **values[plane]) if plane in values else factory

        planes = [p for p in ("vertical", "horizontal") if not isinstance(obj, Mapping) or p in obj]
        return {plane: of(plane) for plane in planes}

    label = str(getattr(obj, "label", short))
    return Controller(short, label, build, spec=canonical, tunables=tunables)


def controller(name_or_spec: str) -> Controller:
    """The :class:`Controller` of a built-in name or of an external spec (module docstring).

    Raises
    ------
    ControllerSpecError
        An unknown name that is no spec, or a spec that does not resolve.
    """
    if isinstance(name_or_spec, Controller):
        return name_or_spec
    if not isinstance(name_or_spec, str):
        raise ControllerSpecError(f"a controller is named by a string, got {type(name_or_spec).__name__}")
    if name_or_spec in BUILTINS:
        return BUILTINS[name_or_spec]
    if is_spec(name_or_spec):
        return _external(_canonical(name_or_spec)[0])     # cached by the absolute spec, not by the cwd
    raise ControllerSpecError(f"unknown controller {name_or_spec!r}: built-ins are {', '.join(BUILTIN_NAMES)}; "
                              "or give 'package.module:callable' or 'path/to/file.py:callable'")
