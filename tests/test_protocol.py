"""Capabilities are declared, not probed: no ``hasattr``/``getattr`` on a model, a system, a
controller or a settings object anywhere in ``geods_cli`` (the protocol is
:class:`~geods_cli.dynamics.systems.Field`, :class:`~geods_cli.dynamics.systems.ManifoldField`,
:class:`~geods_cli.dynamics.systems.Wrapper` and the concrete classes). The call sites left are the
exempt kinds, each listed with its reason; a new probe fails here."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "geods_cli"

#: (module, the object the call inspects) → why it is no probe.
EXEMPT = {
    ("tables/__init__.py", "import_module(f'geods_cli.tables.{_LAZY[name]}')"): "a lazy module attribute",
    ("robot/__init__.py", "importlib.import_module(f'geods_cli.robot.{mod}')"): "a lazy module attribute",
    ("robot/controllers/qp.py", "osqp"): "a library's version check (osqp 1.0 renamed its settings)",
    ("obstacles/task.py", "cfg"): "reflection on a dataclass's fields",
    ("config.py", "obj"): "reflection on a dataclass's fields (the config converter)",
    ("config.py", "meta"): "the range metadata of an annotation (annotated_types)",
    ("config.py", "tp"): "the name of an annotated type",
    ("robot/report.py", "ep"): "reflection on a dataclass's fields (an episode's recorded arrays)",
    ("tables/records.py", "self"): "reflection on a dataclass's fields (a job record's columns by name)",
    ("lasa/experiment.py", "record"): "reflection on a dataclass's fields (a job record's quadratic columns)",
    ("lasa/grid_agreement.py", "cfg"): "reflection on a dataclass's fields (the grid check's settings by name)",
    ("lasa/grid_agreement.py", "protocol"): "reflection on a dataclass's fields (the LASA protocol's settings)",
    ("data/lasa.py", "_package()[0].DataSet"): "a library's data, named by the shape",
    ("data/folder.py", "err"): "the attributes of a library's exception (PyYAML's marks)",
}


def _probes():
    for path in sorted(ROOT.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("hasattr", "getattr") \
                    and node.args:
                yield str(path.relative_to(ROOT)), ast.unparse(node.args[0]), node.lineno


def test_no_capability_is_probed():
    found = list(_probes())
    unlisted = [f"{module}:{line} {obj}" for module, obj, line in found if (module, obj) not in EXEMPT]
    assert not unlisted, "hasattr/getattr probes (declare the capability instead): " + ", ".join(unlisted)
    stale = set(EXEMPT) - {(module, obj) for module, obj, _ in found}
    assert not stale, f"exemptions with no call left: {sorted(stale)}"


def test_the_numpy_twin_declares_the_manifold_protocol():
    """The batched numpy twin is a ManifoldField like the torch systems, so the deployed terms take
    either by declaration (no tuple of look-alike classes)."""
    from geods_cli.dynamics import FirstOrderDS, SPDMatrix
    from geods_cli.dynamics.fast import NumpyDS, TorchFacing, TorchFacingManifold, batched, batched_manifold
    from geods_cli.dynamics.flows import EuclideanizingFlow
    from geods_cli.dynamics.systems import Field, ManifoldField
    from geods_cli.geometry import PsiMLP

    twin = batched_manifold(FirstOrderDS(PsiMLP(2, (4,)), SPDMatrix(2)))
    assert isinstance(twin, TorchFacingManifold) and isinstance(twin, ManifoldField) and isinstance(twin, Field)
    assert isinstance(twin.field, NumpyDS) and isinstance(twin.field, ManifoldField)
    flow = batched(EuclideanizingFlow(2, n_layers=2, n_features=8))
    assert isinstance(flow, TorchFacing) and isinstance(flow, Field) and not isinstance(flow, ManifoldField)
