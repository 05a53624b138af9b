"""A section run in a forked process returns its result, raises its exception in the parent, and stops
when told (study.background)."""

from __future__ import annotations

import os
import signal
import time

import pytest

from study.background import BackgroundSection, BackgroundSectionError
from study.sections import JsonResult, Results


def _sum_of_results(config, results):
    return JsonResult({"sum": config["base"] + results["synthesis"].to_dict()["k"], "pid": os.getpid()})


def _fails(config, results):
    raise ValueError("robustness: bad draws (n must be >= 1)")


def _dies(config, results):
    os._exit(3)


def _sleeps(config, results):
    time.sleep(60)
    return JsonResult({})


def test_the_result_comes_back_from_a_child_that_saw_the_results_so_far():
    results = Results()
    results.add("synthesis", JsonResult({"k": 2.5}))
    section = BackgroundSection("robustness", _sum_of_results, {"base": 1.0}, results)
    value, seconds = section.result()
    assert value.to_dict()["sum"] == 3.5 and value.to_dict()["pid"] != os.getpid()
    assert seconds >= 0.0 and section.process.exitcode == 0


def test_the_childs_exception_is_raised_in_the_parent():
    section = BackgroundSection("robustness", _fails, {}, Results())
    with pytest.raises(ValueError, match=r"bad draws \(n must be >= 1\)"):
        section.result()


def test_a_child_that_dies_without_a_result_is_an_error_naming_it():
    section = BackgroundSection("robustness", _dies, {}, Results())
    with pytest.raises(BackgroundSectionError, match="'robustness' ended without a result.*code 3"):
        section.result()


def test_stop_ends_a_running_child_and_it_ignores_sigint():
    section = BackgroundSection("robustness", _sleeps, {}, Results())
    for _ in range(200):        # until the child ignores SIGINT (its SigIgn mask in /proc)
        with open(f"/proc/{section.process.pid}/status") as status:
            ignored = int(next(line for line in status if line.startswith("SigIgn:")).split()[1], 16)
        if ignored & (1 << (signal.SIGINT - 1)):
            break
        time.sleep(0.05)
    os.kill(section.process.pid, signal.SIGINT)      # Ctrl-C reaches the group; the parent decides
    time.sleep(0.5)
    assert section.process.is_alive()
    section.stop()
    assert not section.process.is_alive() and section.process.exitcode == -signal.SIGTERM


def test_map_forked_keeps_the_order_and_raises_a_failed_call():
    from study.background import map_forked

    scale = 3       # inherited by the forked processes, not pickled
    results = map_forked(lambda item: (item * scale, os.getpid()), range(7), 2)
    assert results[3][0] == 9
    assert [value for value, _ in results] == [3 * i for i in range(7)]
    assert len({pid for _, pid in results}) == 2 and os.getpid() not in {pid for _, pid in results}
    assert map_forked(lambda item: item + 1, [41], 2) == [42]          # one item: in this process
    with pytest.raises(BackgroundSectionError, match="ZeroDivisionError"):
        map_forked(lambda item: 1 / item, [1, 0, 2], 2)
