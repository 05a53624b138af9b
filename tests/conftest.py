"""Suite-wide collection order: the tests marked ``slow`` first.

pytest-xdist hands tests to its two workers in collection order, so a long
end-to-end test collected last can leave one worker idle while the other
finishes it.  Starting with the long ones (and the module kept on one worker,
``xdist_group``) lets the many short tests fill the gaps at the end.  Only the
order changes: every test still runs, and none depends on another's order.
"""

from __future__ import annotations


def _rank(item) -> int:
    if item.get_closest_marker("slow") is not None:
        return 0
    if item.get_closest_marker("xdist_group") is not None:
        return 1
    return 2


def pytest_collection_modifyitems(session, config, items):
    items[:] = sorted(items, key=_rank)   # stable: the file order holds within a rank
