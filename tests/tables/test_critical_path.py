"""The sweep-time estimate: its bounds hold against every schedule of small job sets."""

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geods_cli.tables.critical_path import estimates, lower_bound, lpt_makespan, markdown


def _best(seconds, workers):
    """The optimal makespan by trying every assignment of jobs to workers."""
    best = float("inf")
    for assign in itertools.product(range(workers), repeat=len(seconds)):
        load = [0.0] * workers
        for s, w in zip(seconds, assign):
            load[w] += s
        best = min(best, max(load))
    return best


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.1, 100.0), min_size=1, max_size=7), st.integers(1, 3))
def test_lpt_lies_between_the_bound_and_grahams_factor_of_the_best(seconds, workers):
    best = _best(seconds, workers)
    assert lower_bound(seconds, workers) <= best + 1e-9
    assert best - 1e-9 <= lpt_makespan(seconds, workers) <= (4 / 3 - 1 / (3 * workers)) * best + 1e-9


def test_one_worker_takes_the_total_and_many_take_the_longest_job():
    jobs = {"a": 30.0, "b": 10.0, "c": 20.0, "d": 5.0}
    est = estimates(jobs, workers=(1, 2, 100))
    assert est["longest_job"] == "a" and est["total"] == 65.0
    one, two, many = est["workers"]
    assert one["lpt"] == one["bound"] == 65.0
    assert two["bound"] == 32.5 and two["lpt"] == 35.0  # a+d | c+b
    assert many["lpt"] == many["bound"] == 30.0
    page = markdown(est)
    assert "`a`" in page and "| 100 |" in page


def test_no_jobs_and_bad_worker_counts():
    assert estimates({})["jobs"] == 0 and "No job" in markdown(estimates({}))
    with pytest.raises(ValueError, match="workers"):
        lpt_makespan([1.0], 0)
