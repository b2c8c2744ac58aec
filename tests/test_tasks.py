"""The paper's row a (arm2_demo1) reproduced within its error bars (slow: full training budgets).

Thresholds: the published mean + 2 std under the paper_code convention — first order
0.20 ± 0.16 → 0.52, second order 0.15 ± 0.06 → 0.27 (docs/design.md §4).
"""

import json

import pytest

from geods_cli.commands import run_command


@pytest.mark.slow
@pytest.mark.parametrize("kind,bound", [("first_order", 0.52), ("second_order", 0.27)])
def test_arm2_demo1_dtwd_within_published_error_bar(kind, bound, data_root, workdir):
    train = run_command("train", [f"data.root={data_root}", "dataset=arm2_demo1", f"model={kind}", "seed=0"])
    ev = run_command("evaluate", [f"run={train}", "eval.convention=paper_code", "eval.figures=false"])
    m = json.loads((ev / "metrics.json").read_text())
    assert m["dtwd"] <= bound, m
    assert m["final_distance"] < 0.05  # the rollouts end at the attractor
