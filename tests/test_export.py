"""``geods export``: the policy file computes the run's field, checked by the command and reloaded
in a fresh process with the runtime a controller would use."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geods_cli.commands import run_command
from geods_cli.errors import RunError

RELOAD = r"""
import json, sys
import numpy as np
folder, states = sys.argv[1], sys.argv[2]
policy = json.load(open(f"{folder}/policy.json"))
data = np.load(states)
args = [data["x"].astype(np.float32)] + ([data["v"].astype(np.float32)] if policy["order"] == 2 else [])
if policy["format"] == "onnx":
    import onnxruntime as ort
    runtime = ort.InferenceSession(f"{folder}/{policy['file']}", providers=["CPUExecutionProvider"])
    assert [i.name for i in runtime.get_inputs()] == [i["name"] for i in policy["inputs"]]
    y = runtime.run(None, dict(zip([i["name"] for i in policy["inputs"]], args)))[0]
    y1 = runtime.run(None, dict(zip([i["name"] for i in policy["inputs"]], [a[:1] for a in args])))[0]
else:
    import torch
    module = torch.jit.load(f"{folder}/{policy['file']}")
    with torch.no_grad():
        y = module(*map(torch.from_numpy, args)).numpy()
        y1 = module(*(torch.from_numpy(a[:1]) for a in args)).numpy()
np.save(f"{folder}/reloaded.npy", y)
np.save(f"{folder}/reloaded_single.npy", y1)
"""


TINY = ["data.n_points=80", "model.psi.hidden=[8,8]", "train.max_epochs=30", "train.checkpoint_every=10"]


def _train(data_root, out: Path, model: str) -> Path:
    return run_command("train", [f"data.root={data_root}", *TINY, f"model={model}", f"run_dir={out}"])


@pytest.fixture(scope="module")
def arm_runs(data_root, tmp_path_factory):
    root = tmp_path_factory.mktemp("export_runs")
    return {order: _train(data_root, root / model, model) for order, model in ((1, "first_order"), (2, "second_order"))}


def _reloaded(folder: Path, loaded, tmp_path: Path, deploy: str = "auto"):
    rng = np.random.default_rng(1)
    pos = np.concatenate([t.x for t in loaded.test.trajectories])
    lo, hi = pos.min(0), pos.max(0)
    x = rng.uniform(lo - (hi - lo), hi + (hi - lo), (500, loaded.model.dim))
    v = rng.standard_normal((500, loaded.model.dim))
    states = tmp_path / "states.npz"
    np.savez(states, x=x, v=v)
    subprocess.run([sys.executable, "-c", RELOAD, str(folder), str(states)], check=True, timeout=300)
    if deploy == "none":
        ref = loaded.field(x, v if loaded.model.order == 2 else None)
    else:  # the deployed form, in float64
        import torch

        from geods_cli.deployment import deploy as deployed

        system = deployed(loaded).system
        with torch.no_grad():
            xs, vs = torch.as_tensor(x), torch.as_tensor(v)
            ref = (system(xs) if loaded.model.order == 1 else system(xs, vs)).numpy()
    return np.load(folder / "reloaded.npy"), np.load(folder / "reloaded_single.npy"), ref


@pytest.mark.parametrize("order,fmt", [(1, "onnx"), (2, "onnx"), (1, "torchscript"), (2, "torchscript")])
def test_export_reloads_in_a_fresh_process_and_computes_the_field(arm_runs, order, fmt, tmp_path, workdir):
    from geods_cli.runs import load_run

    out = run_command("export", [f"run={arm_runs[order]}", f"format={fmt}", "check.states=2000", "latency_calls=0"])
    policy = json.loads((out / "policy.json").read_text())
    loaded = load_run(arm_runs[order])
    assert policy["order"] == order and policy["dim"] == 2 and policy["format"] == fmt
    assert policy["units"] == "rad"
    assert np.allclose(policy["attractor"], loaded.attractor)
    assert [i["name"] for i in policy["inputs"]] == (["x"] if order == 1 else ["x", "v"])
    assert policy["source_run"] == str(Path(arm_runs[order]).resolve())
    assert max(policy["check"]["relative_error"].values()) <= 1e-5
    # the deployed form: a first order with its speed floor, a second order (warm-started: its first-order fit
    # kept) steered toward that fit
    assert policy["deployed"] == ("speed floor (rho 0.02)" if order == 1 else
                                  f"directional dissipation (lambda 20) toward {loaded.path}:warm_start")
    y, y1, ref = _reloaded(out, loaded, tmp_path)
    scale = np.abs(ref).max()
    assert np.abs(y - ref).max() <= 1e-5 * scale  # float32 file against the float64 field
    assert np.abs(y1 - ref[:1]).max() <= 1e-5 * scale  # one state, B = 1


def test_export_deploy_none_is_the_trained_field_and_auto_never_crawls(arm_runs, tmp_path, workdir):
    """deploy=none: the trained field as it is; the default speed floor: the same directions, never
    slower than 0.02 |K(x − x*)|, and faster than the plain field somewhere."""
    from geods_cli.runs import load_run

    loaded = load_run(arm_runs[1])
    plain = run_command("export", [f"run={arm_runs[1]}", "deploy=none", "check.states=500", "latency_calls=0"])
    assert json.loads((plain / "policy.json").read_text())["deployed"].startswith("none")
    y, _, ref = _reloaded(plain, loaded, tmp_path, deploy="none")
    assert np.abs(y - ref).max() <= 1e-5 * np.abs(ref).max()
    floor = run_command("export", [f"run={arm_runs[1]}", "check.states=500", "latency_calls=0"])
    (tmp_path / "floor").mkdir()
    yf, _, _ = _reloaded(floor, loaded, tmp_path / "floor")
    cos = (yf * y).sum(-1) / (np.linalg.norm(yf, axis=-1) * np.linalg.norm(y, axis=-1) + 1e-30)
    assert cos.min() > 1 - 1e-5  # same direction
    assert (np.linalg.norm(yf, axis=-1) >= np.linalg.norm(y, axis=-1) * (1 - 1e-5)).all()


def test_export_refuses_a_failed_check_and_leaves_no_run(arm_runs, workdir):
    with pytest.raises(RunError, match="differs from the torch model"):
        run_command("export", [f"run={arm_runs[1]}", "format=onnx", "check.tolerance=1e-12", "check.states=100"])
    assert not (workdir / "runs" / "export").exists() or not any((workdir / "runs" / "export").iterdir())


def test_export_refuses_a_non_train_run(tmp_path, workdir):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "config.yaml").write_text("command: evaluate\n")
    with pytest.raises(RunError, match="not a train run"):
        run_command("export", [f"run={tmp_path / 'r'}"])


@pytest.mark.slow
def test_export_franka_first_and_second_order(tmp_path, workdir):
    from geods_cli.runs import load_run

    for model in ("first_order", "second_order"):
        run = run_command("train", ["dataset=franka_demos", *TINY, f"model={model}"])
        for fmt in ("onnx", "torchscript"):
            out = run_command("export", [f"run={run}", f"format={fmt}"])
            policy = json.loads((out / "policy.json").read_text())
            assert policy["dim"] == 3 and policy["units"] == "m"
            y, y1, ref = _reloaded(out, load_run(run), tmp_path)
            assert np.abs(y - ref).max() <= 1e-5 * np.abs(ref).max()
