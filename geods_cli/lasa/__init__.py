"""The LASA handwriting benchmark (the field's standard; the paper does not report on it).

All 30 shapes (``geods_cli.data.lasa_names()``), EF / first / second order, several seeds (each a
fresh 4/3 split), the evaluation metrics plus the grid stability check of
:mod:`geods_cli.stability`, and columns measured without training: the deployed forms of
the trained models (:mod:`geods_cli.dynamics.deployed`). ``geods lasa`` (``geods reproduce
tables=[lasa]``, :mod:`geods_cli.reproduce`) runs it; ``conf/protocols/lasa.yaml`` is the
protocol, docs/design.md §4.7 its description.

Modules (one concept each):

- :mod:`~geods_cli.lasa.experiment` — the rows: one per shape, trained in scaled units; records back in mm;
- :mod:`~geods_cli.lasa.deploy` — the deployed columns (second order + directional dissipation,
  first order + speed floor);
- :mod:`~geods_cli.lasa.followup` — failed grid starts run again (longer horizon, finer step, exact flow);
- :mod:`~geods_cli.lasa.posthoc` — the cache and the worker processes of those post-sweep measurements;
- :mod:`~geods_cli.lasa.columns` — the deployed columns and follow-ups measured after the sweep, the summary checks;
- :mod:`~geods_cli.lasa.table` — the LASA table and its caption;
- :mod:`~geods_cli.lasa.figures` — streamlines and grid rollouts per shape and per method.
"""
