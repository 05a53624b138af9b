"""One set-up everywhere: the scenario and the controller that a report run flies.

The paper's reproduction (Figs. 5-9, :func:`study.paper.paper_runs.run_setting`)
flies each controller with its tuned parameters from the ledger
(``study/paper/tuning_results.json``, :mod:`study.paper.tuning`) under one of the two
conditions of :mod:`study.paper.conditions`.  The robustness study (Monte Carlo,
uncertainty sweep, disturbances, :mod:`study.montecarlo.robustness`) flies the same
controllers of one condition, :data:`ROBUSTNESS_CONDITION`.  Both go through
this module, which only assembles what :func:`study.paper.paper_runs.controller_setups`
and :func:`study.paper.paper_runs.scenario_for` return; nothing is re-derived and no
number is copied, so a new ledger changes every run at once.

One controller is not in the ledger: the nominal LQR baseline of the
robustness study (``"lqr"``, :func:`lqr_setup`).  It is Drake's
``LinearQuadraticRegulator`` on the nominal linearization with the proposed
controller's tuned Q (its tuned multipliers of
:func:`aurv_drake.design.synthesis.default_weights`, as in the robust design of the
ledger) and R, flown with the proposed controller's tuned outer gains, so it
differs from ``"proposed"`` only in ignoring the polytope.

Usage::

    from aurv_drake.simulation import simulate
    from study.paper.setups import report_setup
    run = simulate(*report_setup("fig9_circle_3d", "realistic", "proposed"))
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping as MappingABC
from dataclasses import dataclass
from types import MappingProxyType
from typing import Iterator, Mapping, Sequence

import numpy as np

from study.paper.paper_runs import SCENARIO_CONTROLLERS, ControllerSetup, RunSetting, controller_setups, scenario_for

__all__ = ["ROBUSTNESS_CONDITION", "CONTROLLERS", "LQR_REASON", "ConditionSetup", "condition_setup",
           "as_condition_setup", "lqr_setup", "tuned_weights", "batch_controller", "setup_record", "report_scenarios",
           "report_setup"]

#: The condition whose tuned controllers (and fins) the robustness study flies.
ROBUSTNESS_CONDITION = "realistic"
#: Every controller a report run can fly: the ledger's (Figs. 5-9) and the robustness study's nominal LQR.
CONTROLLERS = SCENARIO_CONTROLLERS + ("lqr",)
#: Why ``"lqr"`` has no ledger entry (its record's ``reason``).
LQR_REASON = ("not tuned (no ledger entry): Drake's LQR on the nominal linearization with the proposed "
              "controller's tuned Q and R, flown with the proposed controller's tuned outer gains")

_PLANES = ("vertical", "horizontal")


def _frozen(frozen: Mapping | None) -> Mapping:
    from study.paper.tuning import load_frozen

    return frozen if frozen is not None else load_frozen()


def _check_condition(condition: str) -> None:
    from study.paper.conditions import CONDITIONS

    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {tuple(CONDITIONS)}, got {condition!r}")


def _check_controllers(controllers: Sequence[str]) -> None:
    from aurv_drake.loops import registry

    unknown = [name for name in controllers if name not in CONTROLLERS and not registry.is_spec(name)]
    if unknown:
        raise ValueError(f"controller must be one of {CONTROLLERS} or an external spec 'file.py:callable', "
                         f"got {unknown[0]!r}")
    for name in controllers:
        if name not in CONTROLLERS:
            registry.controller(name)        # one-line ControllerSpecError if it does not resolve


def tuned_weights(plane: str, condition: str, seed: int | None = None, frozen: Mapping | None = None):
    """The proposed controller's tuned Q and R of ``plane`` under ``condition`` (a ``DesignWeights``).

    Q is the default Q (:func:`aurv_drake.design.synthesis.default_weights`) times the
    ledger's tuned multipliers ``q_<state>`` of ``"proposed"``; R is the
    default R.  These are the weights of the ledger's robust gain
    (:func:`study.paper.tuning.controller_and_overrides`), here also given to the
    nominal LQR and to the uncertainty sweep's designs.

    Parameters
    ----------
    plane : {"vertical", "horizontal"}
    condition : {"paper", "realistic"}
    seed : int, optional
        Tuning seed (default :data:`study.paper.tuning.SEEDS` [0]).
    frozen : mapping, optional
        The ledger (default :func:`study.paper.tuning.load_frozen`).

    Returns
    -------
    aurv_drake.design.synthesis.DesignWeights

    Raises
    ------
    ValueError
        If ``plane`` or ``condition`` is unknown.

    Examples
    --------
    >>> tuned_weights("horizontal", "realistic").Q.shape
    (2, 2)
    """
    from aurv_drake.model.controllers import PLANE_STATE_NAMES
    from aurv_drake.design.synthesis import DesignWeights, default_weights
    from study.paper.tuning import SEEDS, tuned_parameters

    if plane not in _PLANES:
        raise ValueError(f"plane must be one of {_PLANES}, got {plane!r}")
    _check_condition(condition)
    tuned = tuned_parameters(condition, "proposed", SEEDS[0] if seed is None else seed, _frozen(frozen))[plane]
    base = default_weights(plane)
    multipliers = [float(tuned[f"q_{state}"]) for state in PLANE_STATE_NAMES[plane]]
    return DesignWeights(state=tuple(q * m for q, m in zip(base.state, multipliers)), input=base.input,
                         rationale=f"the proposed controller's tuned multipliers of the default Q ({condition})")


def lqr_setup(condition: str, seed: int | None = None, frozen: Mapping | None = None,
              proposed: ControllerSetup | None = None) -> ControllerSetup:
    """The nominal LQR baseline as flown (module docstring): tuned Q, R of ``"proposed"``, its outer gains.

    Parameters
    ----------
    condition : {"paper", "realistic"}
    seed : int, optional
        Tuning seed (default :data:`study.paper.tuning.SEEDS` [0]).
    frozen : mapping, optional
        The ledger (default :func:`study.paper.tuning.load_frozen`).
    proposed : ControllerSetup, optional
        The ledger's ``"proposed"`` of the same condition and seed (built if not given).

    Returns
    -------
    study.paper.paper_runs.ControllerSetup
        Label ``"lqr"``, state-feedback spec, the proposed controller's outer gains.

    Raises
    ------
    ValueError
        If ``condition`` is unknown.

    Examples
    --------
    >>> lqr_setup("realistic").label
    'lqr'
    """
    from aurv_drake.loops.diagrams import gain_controllers
    from aurv_drake.design.gains import nominal_lqr_gain
    from study.paper.tuning import SEEDS

    _check_condition(condition)
    seed = SEEDS[0] if seed is None else seed
    frozen = _frozen(frozen)
    if proposed is None:
        proposed = condition_setup(condition, seed, frozen, controllers=("proposed",))["proposed"]
    gains = {plane: nominal_lqr_gain(plane, tuned_weights(plane, condition, seed, frozen)) for plane in _PLANES}
    return ControllerSetup("lqr", gain_controllers(gains), dict(proposed.overrides), False,
                           {plane: [float(k) for k in K] for plane, K in gains.items()}, reason=LQR_REASON)


def _key(name: str) -> str:
    """The key of a controller in a :class:`ConditionSetup`: its name, or the registry's short name of a spec."""
    from aurv_drake.loops import registry

    return name if name in CONTROLLERS or not registry.is_spec(name) else registry.controller(name).name


#: The set-ups outside the ledger, each built from the ledger's ``"proposed"`` of the same condition:
#: ``{name: builder(condition, seed, frozen, proposed=...)}``.
DERIVED_SETUPS = MappingProxyType({"lqr": lqr_setup})


@dataclass(frozen=True)
class ConditionSetup(MappingABC):
    """The controllers of one condition as a report run flies them: ``{controller: ControllerSetup}``.

    Attributes
    ----------
    condition : str
        ``"paper"`` or ``"realistic"`` (:data:`study.paper.conditions.CONDITIONS`).
    seed : int
        Tuning seed of the ledger.
    controllers : mapping
        ``{name: study.paper.paper_runs.ControllerSetup}``, the ledger's and, if asked, ``"lqr"``.
    weights : mapping
        ``{plane: DesignWeights}``: the proposed controller's tuned Q and R (:func:`tuned_weights`),
        for designs beside the ledger's (the uncertainty sweep's gains at each p).
    """

    condition: str
    seed: int
    controllers: Mapping[str, ControllerSetup]
    weights: Mapping[str, object]

    def __getitem__(self, name: str) -> ControllerSetup:
        name = _key(name)
        if name not in self.controllers:
            raise KeyError(f"no set-up for controller {name!r}; have {tuple(self.controllers)}")
        return self.controllers[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.controllers)

    def __len__(self) -> int:
        return len(self.controllers)

    @property
    def fins(self):
        """The condition's fin actuator (:class:`aurv_drake.model.controllers.FinLimits`)."""
        from study.paper.conditions import CONDITIONS

        return CONDITIONS[self.condition].fins

    def scenario(self, scenario, controller: str):
        """``scenario`` as ``controller`` flies it: tuned outer gains, corrected-law flag, the condition's fins."""
        return scenario_for(scenario, self[controller], self.fins)

    def record(self, controller: str) -> dict:
        """The JSON record of ``controller`` (:func:`setup_record`)."""
        return setup_record(self[controller])

    def feedback_gains(self) -> dict[str, dict[str, np.ndarray]]:
        """``{controller: {plane: K}}`` of the state-feedback controllers (ANFSMC has none)."""
        return {name: {plane: np.asarray(K, dtype=float) for plane, K in setup.gains.items()}
                for name, setup in self.controllers.items() if setup.gains is not None}


def condition_setup(condition: str, seed: int | None = None, frozen: Mapping | None = None,
                    controllers: Sequence[str] = CONTROLLERS) -> ConditionSetup:
    """The ledger's tuned controllers of ``condition`` (and the nominal LQR if asked), as flown.

    Built on :func:`study.paper.paper_runs.controller_setups` with the condition's
    fins and ``gain_scale`` 1, the setting of the scenarios section.

    Parameters
    ----------
    condition : {"paper", "realistic"}
    seed : int, optional
        Tuning seed (default :data:`study.paper.tuning.SEEDS` [0]).
    frozen : mapping, optional
        The ledger (default :func:`study.paper.tuning.load_frozen`).
    controllers : sequence of str
        Of :data:`CONTROLLERS`, in the order wanted.

    Returns
    -------
    ConditionSetup

    Raises
    ------
    ValueError
        If ``condition`` or a controller is unknown.

    Examples
    --------
    >>> setup = condition_setup("realistic")
    >>> sorted(setup["proposed"].overrides)
    ['approach_angle_rad', 'depth_gain_per_m', 'heading_gain_per_s']
    """
    from study.paper.conditions import CONDITIONS
    from study.paper.tuning import SEEDS

    _check_condition(condition)
    _check_controllers(controllers)
    seed = SEEDS[0] if seed is None else int(seed)
    frozen = _frozen(frozen)
    setting = RunSetting(condition=condition, fins=CONDITIONS[condition].fins, seed=seed)
    ledger = [name for name in controllers if name in SCENARIO_CONTROLLERS or name not in CONTROLLERS]
    derived = [name for name in controllers if name in DERIVED_SETUPS]
    needed = ledger + (["proposed"] if derived and "proposed" not in ledger else [])
    built = controller_setups(setting, frozen, needed) if needed else {}
    for name in derived:
        built[name] = DERIVED_SETUPS[name](condition, seed, frozen, proposed=built["proposed"])
    weights = {plane: tuned_weights(plane, condition, seed, frozen) for plane in _PLANES}
    return ConditionSetup(condition, seed, {_key(name): built[_key(name)] for name in controllers}, weights)


def as_condition_setup(setup, condition: str | None = None) -> ConditionSetup:
    """``setup`` as a :class:`ConditionSetup`.

    A ConditionSetup is used as it is; a condition name gives the ledger's controllers of it; a mapping
    ``{controller: {plane: K}}`` of state-feedback gains gives the ledger's controllers of ``condition``
    (default :data:`ROBUSTNESS_CONDITION`), after checking that those gains are the ledger's.

    Raises
    ------
    ValueError
        Gains that are not the ledger's, or a ``condition`` other than the set-up's.
    TypeError
        ``setup`` is none of the three.
    """
    if isinstance(setup, ConditionSetup):
        if condition is not None and condition != setup.condition:
            raise ValueError(f"condition {condition!r} differs from the set-up's condition {setup.condition!r}")
        return setup
    if isinstance(setup, str):
        if condition is not None and condition != setup:
            raise ValueError(f"condition {condition!r} differs from the set-up's condition {setup!r}")
        return condition_setup(setup)
    if not isinstance(setup, Mapping):
        raise TypeError("the robustness study flies the ledger's controllers: pass a study.paper.setups."
                        "ConditionSetup, a condition name or the ledger's gains {controller: {plane: K}}, got "
                        f"{type(setup).__name__}")
    built = condition_setup(condition or ROBUSTNESS_CONDITION)
    ledger = built.feedback_gains()
    for name, planes in setup.items():
        if name not in ledger:
            raise ValueError(f"gains: controller {name!r} has no state-feedback gains in the set-up; allowed "
                             f"{tuple(ledger)}")
        for plane, K in planes.items():
            given = np.ravel(np.asarray(K, dtype=float))
            if plane not in ledger[name] or not np.array_equal(given, ledger[name][plane]):
                raise ValueError(f"gains[{name!r}][{plane!r}] = {np.ravel(K).tolist()} is not the gain the ledger's "
                                 f"set-up flies under condition {built.condition!r} "
                                 f"({ledger[name].get(plane, np.array([])).tolist()}): the robustness study flies "
                                 "the ledger's controllers only")
    return built


def batch_controller(setup: ControllerSetup) -> dict:
    """The controller fields of a :class:`aurv_drake.fast.monte_carlo.BatchJob` (or
    :class:`study.montecarlo.engine.DrawnJob`) that flies ``setup``.

    Parameters
    ----------
    setup : study.paper.paper_runs.ControllerSetup

    Returns
    -------
    dict
        ``{"controller": "gains" | "corrected" | "anfsmc", "gains": {plane: (n,) K} or None,
        "anfsmc": AnfsmcGains or None, "max_yaw_rate": r_max [rad/s]}``; the
        outer gains are the scenario's (:meth:`ConditionSetup.scenario`).

    Raises
    ------
    ValueError
        If ``setup`` has neither gains nor ANFSMC gains.

    Examples
    --------
    >>> batch_controller(condition_setup("realistic", controllers=("anfsmc",))["anfsmc"])["controller"]
    'anfsmc'
    """
    from aurv_drake.model.corrected import DEFAULT_MAX_YAW_RATE

    if setup.external is not None:
        if setup.values:
            raise ValueError(f"controller {setup.label!r}: a Monte Carlo batch flies an external controller with "
                             f"its factory's defaults, not the values {dict(setup.values)}")
        return {"controller": setup.external, "gains": None, "anfsmc": None, "max_yaw_rate": DEFAULT_MAX_YAW_RATE}
    if setup.anfsmc is not None:
        return {"controller": "anfsmc", "gains": None, "anfsmc": setup.anfsmc, "max_yaw_rate": DEFAULT_MAX_YAW_RATE}
    if setup.gains is None:
        raise ValueError(f"controller {setup.label!r}: a set-up needs state-feedback gains or ANFSMC gains")
    gains = {plane: np.asarray(K, dtype=float).reshape(-1) for plane, K in setup.gains.items()}
    if setup.corrected:
        return {"controller": "corrected", "gains": gains, "anfsmc": None, "max_yaw_rate": setup.max_yaw_rate}
    return {"controller": "gains", "gains": gains, "anfsmc": None, "max_yaw_rate": DEFAULT_MAX_YAW_RATE}


def setup_record(setup: ControllerSetup) -> dict:
    """What a controller flew, JSON-ready.

    Parameters
    ----------
    setup : study.paper.paper_runs.ControllerSetup

    Returns
    -------
    dict
        ``{"gains", "outer_gains", "corrected_laws", "ledger"}`` as
        ``results.json["controllers"][condition][name]`` has them, plus
        ``"max_yaw_rate_rad_s"`` (corrected laws), ``"anfsmc_gains"``
        (ANFSMC) and, for ``"lqr"``, ``"ledger": False`` with its ``"reason"``.

    Examples
    --------
    >>> setup_record(condition_setup("realistic", controllers=("lqr",))["lqr"])["ledger"]
    False
    """
    record = {"gains": None if setup.gains is None else {p: [float(k) for k in K] for p, K in setup.gains.items()},
              "outer_gains": {k: float(v) for k, v in setup.overrides.items()},
              "corrected_laws": bool(setup.corrected), "ledger": setup.label in SCENARIO_CONTROLLERS}
    if setup.max_yaw_rate is not None:
        record["max_yaw_rate_rad_s"] = float(setup.max_yaw_rate)
    if setup.anfsmc is not None:
        record["anfsmc_gains"] = dataclasses.asdict(setup.anfsmc)
    if setup.external is not None:
        record["spec"] = setup.external
        record["values"] = {k: ({plane: float(x) for plane, x in v.items()} if isinstance(v, Mapping) else float(v))
                            for k, v in setup.values.items()}
    if not record["ledger"]:
        record["reason"] = setup.reason or (
            ("an external controller tuned with the built-ins' budget and objective (study.compare --tune)"
             if setup.values else "an external controller: its factory's defaults, the proposed controller's "
                                  "tuned outer gains")
            if setup.external is not None else "not in the ledger")
    return record


def report_scenarios(quick: bool = False) -> dict[str, object]:
    """``{name: scenario}`` of the report runs, before any set-up is applied.

    The scenarios of Figs. 5-9 and our variants
    (:func:`study.paper.paper_runs.study_scenarios`); the robustness missions
    (:func:`study.montecarlo.missions.mission_scenarios`) and the sweep's yaw steps
    are the same scenarios at full length.  ``quick``: the robustness
    study's shortened (120 s) circle, depth-step and yaw-step missions
    replace their full-length ones.
    """
    from study.paper.paper_runs import study_scenarios

    scenarios = dict(study_scenarios())
    if quick:
        from study.montecarlo.missions import mission_scenarios, sweep_scenarios

        scenarios.update(mission_scenarios(quick=True))
        scenarios.update({s.name: s for s in sweep_scenarios(quick=True).values()})
    return scenarios


def report_setup(scenario_name: str, condition: str, controller: str, seed: int | None = None, *,
                 quick: bool = False, frozen: Mapping | None = None):
    """The scenario and the controller exactly as a report run flew them.

    Figs. 5-9 (and our variants) under ``condition`` as the scenarios section
    runs them (:func:`study.paper.paper_runs.run_setting`), and the robustness
    missions as the Monte Carlo, the sweep and the disturbance runs fly them
    (condition :data:`ROBUSTNESS_CONDITION`, on the nominal vehicle).
    Usage: ``simulate(*report_setup("fig9_circle_3d", "realistic", "proposed"))``.

    Parameters
    ----------
    scenario_name : str
        A key of :func:`report_scenarios`, e.g. ``"fig9_circle_3d"``.
    condition : {"paper", "realistic"}
    controller : str
        One of :data:`CONTROLLERS` (``"lqr"``: the robustness study's nominal LQR).
    seed : int, optional
        Tuning seed (default :data:`study.paper.tuning.SEEDS` [0]).
    quick : bool
        The robustness study's quick (120 s) missions (:func:`report_scenarios`).
    frozen : mapping, optional
        The ledger (default :func:`study.paper.tuning.load_frozen`, ``study/paper/tuning_results.json``).

    Returns
    -------
    (scenario, controller_factory)
        The scenario with the controller's tuned outer gains, corrected-law
        flag and the condition's fins, and the inner controller (a
        ``ControllerSpec`` of :mod:`aurv_drake.loops.diagrams`): the two arguments of
        :func:`aurv_drake.simulation.simulate`.

    Raises
    ------
    ValueError
        If ``scenario_name``, ``condition`` or ``controller`` is unknown (the
        message names the allowed values).

    Examples
    --------
    >>> from aurv_drake.simulation import simulate
    >>> scenario, controller = report_setup("fig9_circle_3d", "realistic", "proposed")
    >>> run = simulate(scenario, controller)   # doctest: +SKIP
    """
    scenarios = report_scenarios(quick)
    if scenario_name not in scenarios:
        raise ValueError(f"scenario_name must be one of {tuple(scenarios)}, got {scenario_name!r}")
    _check_condition(condition)
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    setup = condition_setup(condition, seed, frozen, controllers=(controller,))
    return setup.scenario(scenarios[scenario_name], controller), setup[controller].spec
