"""The search box of the ANFSMC baseline's equal-effort tuning (:mod:`aurv_drake.model.anfsmc`).

The registry's tunables of ``"anfsmc"`` (:mod:`aurv_drake.loops.registry`) and the tuning scripts
(``study.paper.tuning``, ``study.paper.tune_anfsmc``) read the box and the start from here;
:func:`channel_from_values` builds the gains of one searched point.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

from aurv_drake.model.anfsmc import AnfsmcGains, ChannelGains

__all__ = ["SEARCH_BOX", "SEARCH_START", "channel_from_values"]

#: Searched gains and their box per plane (natural units of ChannelGains), searched on log scale by
#: the equal-effort tuning (``study.paper.tuning``, ``study.paper.tune_anfsmc``); the registry's
#: tunables of ``"anfsmc"`` (:mod:`aurv_drake.loops.registry`).
_COMMON_BOX = {
    "surface_slope": (0.05, 5.0),
    "surface_boundary": (0.005, 2.0),
    "surface_rate_boundary": (0.005, 20.0),
    "switching_gain": (0.005, 0.4),
    "adaptation_rate": (1e-3, 10.0),
    "reference_filter_time": (0.1, 20.0),
    "surface_filter_time": (0.05, 5.0),
}
SEARCH_BOX = {"vertical": dict(_COMMON_BOX, reference_limit=(0.05, 1.0)),
              "horizontal": dict(_COMMON_BOX, reference_limit=(0.01, 0.5))}
#: Start of the search (a generic, untuned guess).
SEARCH_START = {plane: ChannelGains(surface_slope=0.5, surface_boundary=0.1, surface_rate_boundary=0.1,
                                    switching_gain=0.1, adaptation_rate=0.1, consequent_bound=0.4,
                                    reference_filter_time=1.0, reference_limit=limit, surface_filter_time=0.5)
                for plane, limit in (("vertical", 0.5), ("horizontal", 0.2))}


def channel_from_values(plane: str, values: Mapping[str, float]) -> AnfsmcGains:
    """The :class:`AnfsmcGains` whose ``plane`` channel has the searched gains ``values`` (the keys of
    :data:`SEARCH_BOX`) on :data:`SEARCH_START`, ϑ_max = max(the tuned ϑ_max, K) (the consequent bound
    must hold the switching gain); the other channel keeps its tuned defaults."""
    frozen = AnfsmcGains().pitch if plane == "vertical" else AnfsmcGains().yaw
    channel = {name: float(values[name]) for name in SEARCH_BOX[plane]}
    channel["consequent_bound"] = max(frozen.consequent_bound, channel["switching_gain"])
    gains = dataclasses.replace(SEARCH_START[plane], **channel)
    return AnfsmcGains(**{("pitch" if plane == "vertical" else "yaw"): gains})
