"""Typed configuration of the table commands (``geods reproduce``; ``geods lasa`` is the same
command with ``tables=[lasa]``).

An *experiment* (``conf/protocols/<name>.yaml``) is the versioned set of hyperparameters behind
one table: rows × methods × repetitions, each cell one ``geods train`` run (plus evaluation),
given as ``geods train`` overrides, so every number in a table traces back to a command a user
can type. Validated with :func:`geods_cli.config.typed` like every other command config.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Annotated, Literal, Optional

from annotated_types import Ge, Interval

from geods_cli.config import AboveOne, DeploySpec, DirectionalSpec, NonNegative, NonNegativeInt, Positive, PositiveInt, typed
from geods_cli.errors import ConfigError

LAUNCHERS_BUILTIN = ("inline",)
"""``inline``: run the jobs one after the other in this process, without Hydra (debugging)."""


REGRESSION_FACTOR = 10.0
"""A model whose training loss ends above this × the lowest its run reached blew up below the divergence checks."""

Table = Literal["evaluation", "training", "ablation", "lasa", "obstacles", "lasa_defaults", "robot", "grid_check"]
SplitMode = Literal["random", "exhaustive"]


@dataclass
class RecoveryConfig:
    """What to do when a training run diverges (NaN, explosion, a final loss above its start, or a
    final loss far above the lowest of its run).

    Attempt ``k`` (``k = 1 .. retries``) restarts from scratch with ``lr × lr_factor**k`` and the
    gradient norm clipped at ``grad_clip``; every attempt is kept and reported.
    """

    retries: NonNegativeInt = 2
    lr_factor: Annotated[float, Interval(gt=0, le=1)] = 0.5
    grad_clip: Optional[Positive] = 1.0
    soft_factor: Optional[Positive] = 1.0  # final loss > soft_factor × first loss counts as diverged (null: off)
    # final loss > regression_factor × the lowest loss of the run counts as diverged (null: off, the blow-up is
    # only marked ↑ in the tables): an Adam jump that stayed up, far below the 1e6 × explosion check;
    # > 1, since a model's final loss over its run's lowest is >= 1
    regression_factor: Optional[AboveOne] = REGRESSION_FACTOR


@dataclass
class StabilityConfig:
    """CONDOR-style check: roll out from a ``grid × grid`` lattice over the data's bounding box
    enlarged by ``margin`` (30 %: each side pushed out by 15 % of the box) and count the starts
    that end farther than ``tol`` × the data's extent (largest side of its box) from the attractor.
    """

    enabled: bool = False
    grid: PositiveInt = 10
    margin: NonNegative = 0.3
    tol: Positive = 0.01
    horizon: Positive = 300.0
    dt: Positive = 0.01
    # integrator: None (Euler / semi-implicit Euler by order), or one named
    method: Optional[Literal["euler", "semi_implicit", "rk4", "exact"]] = None


@dataclass
class GridConfig:
    """Rows ``L<l>-W<w>`` with ``model.psi.hidden=[w]*l`` for every layer count and width."""

    layers: list[PositiveInt] = field(default_factory=list)
    widths: list[PositiveInt] = field(default_factory=list)


@dataclass
class LasaRowsConfig:
    """Rows = LASA shapes, trained in scaled units (``length_scale`` × mm)."""

    shapes: list[str] = field(default_factory=list)  # empty: all 30
    length_scale: Positive = 0.1  # mm -> training units (0.1: centimetres)


@dataclass
class DeployConfig:
    """A table column measured without training: the ``base`` second-order model of each (row, rep)
    plus directional dissipation toward the ``reference`` first-order model of the same split (the
    paper's deployment of a second-order DS; :mod:`geods_cli.lasa.deploy`), its settings the
    ``deploy`` group's (:class:`~geods_cli.config.DirectionalSpec`, relative to the training data)."""

    enabled: bool = False
    label: str = "second_order_dd"
    base: str = "second_order"
    reference: str = "first_order"
    directional: DirectionalSpec = field(default_factory=DirectionalSpec)
    eval_substeps: PositiveInt = 1  # the column's evaluation: integrator steps per rollout sample (each eval_dt / eval_substeps)


@dataclass
class SpeedFloorConfig:
    """A table column measured without training: each (row, rep)'s ``base`` first-order model
    reparametrised in time, ẋ = s(x) f(x), s = max(1, ρ|K(x − x*)|/|f(x)|): same paths and
    Lyapunov function, never slower than ρ × the flat-space speed (:mod:`geods_cli.lasa.deploy`)."""

    enabled: bool = False
    label: str = "first_order_sf"
    base: str = "first_order"
    floor: Optional[Positive] = None  # rho: the slowest speed as a fraction of |K(x - x*)|; None: the deploy group's

    @property
    def rho(self) -> float:
        """ρ: ``floor``, else the deploy group's :attr:`~geods_cli.config.DeploySpec.speed_floor`."""
        return DeploySpec.speed_floor if self.floor is None else float(self.floor)


@dataclass
class FollowupConfig:
    """After the sweep, re-run each listed method's failed grid starts to ``horizon`` s (None: off)
    to tell slow convergence from a stuck start (:mod:`geods_cli.lasa.followup`)."""

    horizon: Optional[Positive] = None
    methods: list[str] = field(default_factory=list)  # empty: every method with a grid check (deployed one included)


@dataclass
class RefineConfig:
    """After the sweep, re-run each listed method's failed grid starts with the finer step ``dt``
    (None: off) over the grid's horizon, to tell the system's failures from the integrator's
    (:mod:`geods_cli.lasa.followup`)."""

    dt: Optional[Positive] = None
    methods: list[str] = field(default_factory=list)  # empty: every method with a grid check


@dataclass
class ExactConfig:
    """After the sweep, re-run each listed method's failed grid starts through the model's exact,
    closed-form flow (the Euclideanizing Flow's; no time step) over the grid's horizon: what still
    fails is the model's, the rest the integrator's (:mod:`geods_cli.lasa.followup`)."""

    methods: list[str] = field(default_factory=list)  # empty: off (only some models have an exact flow)


@dataclass
class ExperimentConfig:
    """One table's runs: rows × methods × ``reps`` (seed = split seed = ``seed_offset + rep``, or with
    ``splits: exhaustive`` the ``rep``-th of every train set, ``data.split_index = rep``)."""

    name: str = ""
    description: str = ""
    rows: dict[str, list[str]] = field(default_factory=dict)  # row label -> geods train overrides
    grid: GridConfig = field(default_factory=GridConfig)
    lasa: Optional[LasaRowsConfig] = None
    methods: dict[str, list[str]] = field(default_factory=dict)  # method label -> overrides
    reps: PositiveInt = 5
    seed_offset: NonNegativeInt = 0
    # random: rep r draws its 4/3 split from seed seed_offset + r; exhaustive: rep r trains on the r-th of all
    # C(n, n_train) train sets (data.split_index = r; reps up to 35 for 4 of 7), seed seed_offset + r for the model
    splits: SplitMode = "random"
    only_rows: list[str] = field(default_factory=list)  # run a subset (empty: all); results stay reusable
    only_methods: list[str] = field(default_factory=list)
    common: list[str] = field(default_factory=list)  # overrides of every run (before row/method)
    evaluate: bool = True
    eval_dt: Positive = 0.01
    eval_horizon: Positive = 20.0
    test_mse: bool = False
    stability: StabilityConfig = field(default_factory=StabilityConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    deploy: DeployConfig = field(default_factory=DeployConfig)
    speed_floor: SpeedFloorConfig = field(default_factory=SpeedFloorConfig)
    followup: FollowupConfig = field(default_factory=FollowupConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    exact: ExactConfig = field(default_factory=ExactConfig)


@dataclass
class TimingConfig:
    """Seconds per epoch of each method measured side by side in one process (the training
    table's ratios): ``rounds`` rounds, each timing ``steps`` full-batch steps of every method in
    turn after ``warmup`` untimed ones; the median step is reported."""

    enabled: bool = True
    dataset: str = "arm2_demo1"
    methods: dict[str, list[str]] = field(default_factory=dict)
    common: list[str] = field(default_factory=list)
    steps: PositiveInt = 10
    rounds: PositiveInt = 5
    warmup: NonNegativeInt = 3
    threads: PositiveInt = 1


@dataclass
class ObstaclesTableConfig:
    """The obstacle scenarios of ``geods obstacles suite=all``, over the flat fields and a learned
    two-link-arm field: the first-order run ``arm2_run``, or one trained first with ``geods train
    dataset=arm2_demo1 model=first_order`` plus ``train``."""

    arm2_run: Optional[str] = None
    train: list[str] = field(default_factory=list)      # overrides of that training
    overrides: list[str] = field(default_factory=list)  # geods obstacles overrides, over every entry's presets


@dataclass
class LasaDefaultsConfig:
    """What a user gets on LASA with the default options: ``geods train dataset=lasa/<Shape>
    model=first_order`` then ``geods evaluate`` (its grid check of the trained and deployed flow),
    every shape of ``shapes`` (empty: all 30), one seed."""

    seed: NonNegativeInt = 0
    shapes: list[str] = field(default_factory=list)
    train: list[str] = field(default_factory=list)     # overrides of every training (none: the defaults)
    evaluate: list[str] = field(default_factory=list)  # overrides of every evaluation


@dataclass
class GridCheckTableConfig:
    """The grid stability check against a reference on every LASA shape of ``shapes`` (empty: all
    30), one seed (:mod:`geods_cli.lasa.grid_agreement`): the first and second order trained with
    ``train=fast`` (plus ``train``), three forms (first order, deployed first order, deployed second
    order), each checked by the default check (``accuracy``), the reference (the same integrator at
    ``reference_accuracy``, every start to the horizon) and the fixed-step check. The grid settings
    left null are the LASA protocol's (``lasa.stability``)."""

    seed: NonNegativeInt = 0
    shapes: list[str] = field(default_factory=list)
    train: list[str] = field(default_factory=list)  # overrides of both trainings (after train=fast)
    grid: Optional[PositiveInt] = None              # null: lasa.stability's (as margin, tol, horizon, dt)
    margin: Optional[NonNegative] = None
    tol: Optional[Positive] = None
    horizon: Optional[Positive] = None
    dt: Optional[Positive] = 0.01                   # the fixed step of geods evaluate's check (the protocol's 0.002: 5 x)
    accuracy: Positive = 1e-4                       # the default check's tolerance (share of the threshold)
    reference_accuracy: Positive = 1e-7             # the reference's
    # forms whose reference keeps the early exit (a start stops once its Lyapunov certificate proves arrival) instead
    # of running every start to the horizon
    reference_certified: list[Literal["first_order", "first_order_deployed", "second_order_deployed"]] = field(
        default_factory=lambda: ["second_order_deployed"])  # directional dissipation: too fine to the horizon


RobotController = Literal["operational_space", "qp_ik", "qp_id"]
RobotScenario = Literal["nominal", "push", "obstacle"]


@dataclass
class RobotTableConfig:
    """The robot table (:func:`geods_cli.tables.robot.robot_table`): ``geods simulate`` of each of
    ``controllers`` in each of ``scenarios`` on the test demonstrations of two franka_demos train
    runs, the first order (operational_space, qp_ik) and the second order (qp_id).

    ``first_run`` / ``second_run``: train runs to reuse; null trains them with
    ``conf/experiment/franka_first_order.yaml`` and ``franka_second_order.yaml`` plus ``train``,
    the second started from the first (``init_from``: incremental learning). ``simulate_runs``
    (finished ``geods simulate`` runs): only the table from them, nothing trained or simulated."""

    first_run: Optional[str] = None
    second_run: Optional[str] = None
    simulate_runs: list[str] = field(default_factory=list)
    controllers: list[RobotController] = field(default_factory=lambda: ["operational_space", "qp_ik", "qp_id"])
    scenarios: list[RobotScenario] = field(default_factory=lambda: ["nominal", "push", "obstacle"])
    train: list[str] = field(default_factory=list)     # overrides of both trainings
    simulate: list[str] = field(default_factory=list)  # overrides of every geods simulate call


@dataclass
class SweepConfig:
    """How the jobs run: a Hydra launcher (``joblib`` on the cores of one machine, ``basic``
    sequential, ``slurm`` = conf/hydra/launcher/slurm.yaml) or ``inline`` (no Hydra)."""

    launcher: str = "joblib"
    n_jobs: Annotated[int, Ge(-1)] = 2  # joblib workers; -1: all cores (0 is refused by check_sweep)
    extra: list[str] = field(default_factory=list)  # further Hydra overrides, e.g. hydra.launcher.partition=cpu
    run: bool = True  # false: no training, the tables from the jobs finished so far (the others marked missing)
    # false: the LASA table's post-sweep measurements (deployed columns, grid re-runs) read from the cache only, those
    # not measured yet left out and counted; true measures them (also with run=false: new deployments of cached jobs)
    measure: bool = True


@dataclass
class ReproduceConfig:
    """``geods reproduce`` (and ``geods lasa`` = the same with ``tables=[lasa]``)."""

    profile: Literal["full", "quick"] = "full"
    tables: list[Table] = field(default_factory=lambda: ["evaluation", "training", "ablation", "obstacles", "robot"])
    evaluation: ExperimentConfig = field(default_factory=ExperimentConfig)
    ablation: ExperimentConfig = field(default_factory=ExperimentConfig)
    lasa: ExperimentConfig = field(default_factory=ExperimentConfig)
    training: TimingConfig = field(default_factory=TimingConfig)
    obstacles: ObstaclesTableConfig = field(default_factory=ObstaclesTableConfig)
    lasa_defaults: LasaDefaultsConfig = field(default_factory=LasaDefaultsConfig)
    robot: RobotTableConfig = field(default_factory=RobotTableConfig)
    grid_check: GridCheckTableConfig = field(default_factory=GridCheckTableConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)
    jobs_dir: str = "runs/tables/jobs"
    out_dir: Optional[str] = None
    data_root: str = "datasets"
    figures: bool = True
    figure_rep: NonNegativeInt = 0  # LASA: the repetition drawn in the streamline figures
    docs_dir: Optional[str] = None  # a folder (docs/results): rewrite the results page of each table there
    name: str = ""


def check_experiment(exp: ExperimentConfig, where: str) -> None:
    """Reject an experiment that cannot produce a table, with a message naming the key: each
    field's type, choices and range (:func:`geods_cli.config.typed`, also for an experiment built
    in Python), then the rules between fields."""
    typed(ExperimentConfig, asdict(exp), where)
    if not exp.methods:
        raise ConfigError(f"{where}.methods is empty; give at least one method (label: [train overrides])")
    if not (exp.rows or exp.grid.layers or exp.lasa is not None):
        raise ConfigError(f"{where} has no rows; set {where}.rows, {where}.grid or {where}.lasa")
    if bool(exp.grid.layers) != bool(exp.grid.widths):
        raise ConfigError(f"{where}.grid needs both layers and widths")
    unknown = sorted(set(exp.only_methods) - set(exp.methods))
    if unknown:
        raise ConfigError(f"{where}.only_methods names unknown methods {unknown}; choose from {list(exp.methods)}")
    if exp.deploy.enabled:
        d = exp.deploy
        missing = [m for m in (d.base, d.reference) if m not in exp.methods]
        if missing:
            raise ConfigError(f"{where}.deploy names methods {missing} that {where}.methods lacks; choose from {list(exp.methods)}")
        if d.label in exp.methods:
            raise ConfigError(f"{where}.deploy.label {d.label!r} is already a trained method; pick another label")
        from geods_cli.dynamics.deployed import DirectionalParams  # the term's own rules (torch loads only here)

        o = d.directional
        try:
            DirectionalParams(o.strength, in_metric=o.in_metric, norm=o.norm, energy_cap=o.energy_cap,
                              energy_floor=o.energy_floor, descent_budget=o.descent_budget, speed_scale=o.speed_scale,
                              gate_at_rest=o.gate_at_rest, gate_mode=o.gate_mode)
        except ValueError as err:
            raise ConfigError(f"{where}.deploy.{err}") from None
    if exp.speed_floor.enabled:
        sf = exp.speed_floor
        if sf.base not in exp.methods:
            raise ConfigError(f"{where}.speed_floor.base {sf.base!r} is not in {where}.methods; choose from {list(exp.methods)}")
        if sf.label in exp.methods or (exp.deploy.enabled and sf.label == exp.deploy.label):
            raise ConfigError(f"{where}.speed_floor.label {sf.label!r} is already a column; pick another label")
    known = (list(exp.methods) + ([exp.deploy.label] if exp.deploy.enabled else [])
             + ([exp.speed_floor.label] if exp.speed_floor.enabled else []))
    f, rf, ex = exp.followup, exp.refine, exp.exact
    for name, on in (("followup", f.horizon is not None), ("refine", rf.dt is not None), ("exact", bool(ex.methods))):
        if on and not exp.stability.enabled:
            raise ConfigError(f"{where}.{name} needs {where}.stability.enabled=true (it re-runs the grid's failed starts)")
    if f.horizon is not None and not f.horizon > exp.stability.horizon:
        raise ConfigError(f"{where}.followup.horizon ({f.horizon:g} s) must exceed {where}.stability.horizon "
                          f"({exp.stability.horizon:g} s); or set it to null to turn the follow-up off")
    if rf.dt is not None and not rf.dt < exp.stability.dt:
        raise ConfigError(f"{where}.refine.dt ({rf.dt:g} s) must be below {where}.stability.dt "
                          f"({exp.stability.dt:g} s); or set it to null to turn the re-run off")
    for name, cfg, on in (("followup", f, f.horizon is not None), ("refine", rf, rf.dt is not None),
                          ("exact", ex, bool(ex.methods))):
        unknown = sorted(set(cfg.methods) - set(known))
        if on and unknown:
            raise ConfigError(f"{where}.{name}.methods names unknown methods {unknown}; choose from {known}")
    for label in list(exp.rows) + list(exp.methods):
        if not label or "/" in label or label.startswith("."):
            raise ConfigError(f"{where}: row/method label {label!r} must be a plain name (no '/')")


def check_reproduce(cfg: ReproduceConfig) -> None:
    """Reject a reproduction that cannot run: each field's type, choices and range
    (:func:`geods_cli.config.typed`), then the rules between fields of each requested table."""
    typed(ReproduceConfig, asdict(cfg))
    if "evaluation" in cfg.tables or "training" in cfg.tables:
        check_experiment(cfg.evaluation, "evaluation")
    if "ablation" in cfg.tables:
        check_experiment(cfg.ablation, "ablation")
    if "lasa" in cfg.tables:
        check_experiment(cfg.lasa, "lasa")
        if cfg.lasa.lasa is None:
            raise ConfigError("lasa.lasa is missing: give lasa.lasa.shapes (empty: all 30) and lasa.lasa.length_scale")
    if "lasa_defaults" in cfg.tables and cfg.lasa_defaults.shapes:
        from geods_cli.data.lasa import lasa_shapes

        unknown = sorted(set(cfg.lasa_defaults.shapes) - set(lasa_shapes()))
        if unknown:
            raise ConfigError(f"lasa_defaults.shapes: unknown shape(s) {', '.join(unknown)}; choose from "
                              f"{', '.join(lasa_shapes())}")
    if "robot" in cfg.tables:
        check_robot(cfg.robot)
    if "grid_check" in cfg.tables and cfg.grid_check.shapes:
        from geods_cli.data.lasa import lasa_shapes

        unknown = sorted(set(cfg.grid_check.shapes) - set(lasa_shapes()))
        if unknown:
            raise ConfigError(f"grid_check.shapes: unknown shape(s) {', '.join(unknown)}; choose from "
                              f"{', '.join(lasa_shapes())}")
    check_sweep(cfg.sweep)


def check_robot(r: RobotTableConfig) -> None:
    """Reject a robot table that cannot be built, before anything runs: run folders that are not
    there, nothing to simulate, and ``train`` / ``simulate`` overrides that ``geods train`` /
    ``geods simulate`` refuse (composed here, each message prefixed with its key)."""
    from pathlib import Path

    if r.simulate_runs:
        if r.first_run or r.second_run:
            raise ConfigError("robot.simulate_runs tabulates finished simulate runs and trains nothing; drop "
                              "robot.first_run / robot.second_run, or set robot.simulate_runs=[] to simulate them")
        for i, run in enumerate(r.simulate_runs):
            if not (Path(run) / "metrics.json").is_file():
                raise ConfigError(f"robot.simulate_runs[{i}] = {run!r} is not a finished geods simulate run (no "
                                  "metrics.json); pass the folders geods simulate printed")
        return
    for key, run in (("first_run", r.first_run), ("second_run", r.second_run)):
        if run is not None and not Path(run).is_dir():
            raise ConfigError(f"robot.{key} = {run!r} is not a directory; pass a franka_demos geods train run, or "
                              f"robot.{key}=null to train one")
    if not r.controllers or not r.scenarios:
        raise ConfigError("robot.controllers and robot.scenarios must each name at least one; or give "
                          "robot.simulate_runs to tabulate finished simulate runs")
    from geods_cli.compose import compose_typed
    from geods_cli.config import TrainConfig

    try:
        compose_typed(TrainConfig, "train", ["experiment=franka_first_order", *r.train])
    except ConfigError as err:
        raise ConfigError(f"robot.train: {err}") from None
    from geods_cli.robot.task import SimulateConfig, simulate_settings

    try:
        sim = compose_typed(SimulateConfig, "simulate", ["run=unset", *r.simulate])
        for controller in r.controllers:
            simulate_settings(replace(sim, controller=controller))
    except ConfigError as err:
        raise ConfigError(f"robot.simulate: {err}") from None


def check_sweep(s: SweepConfig) -> None:
    if s.n_jobs == 0:
        raise ConfigError(f"sweep.n_jobs must be >= 1 (or -1: all cores), got {s.n_jobs}")
    if not s.launcher:
        raise ConfigError("sweep.launcher is empty; use joblib, basic, slurm or inline")
