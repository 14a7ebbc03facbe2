"""``rigtwin calibrate``: fit rig parameters to published summary statistics (CMA-ES).

Where ``rigtwin identify`` fits the twin to recorded signals, calibration fits it to *numbers*: the
statistics a paper reports about its conditions (Table I's ``cp(η)``, force levels, the α and β of
Tables III–IV). The stage, in the order data flows through it:

- :mod:`~rigtwin.pipeline.calibrate.targets` — the targets file (``TARGETS.toml``): what each
  target measures, its value, tolerance or uncertainty and source; validated as a whole;
- :mod:`~rigtwin.pipeline.calibrate.space` — the free parameters, their bounds and start
  (``--params`` or the file's ``[parameters]``), and how a parameter vector becomes a rig;
- :mod:`~rigtwin.pipeline.calibrate.objective` — one candidate evaluated by the sweep's machinery
  (``rigtwin.pipeline.sweep.evaluate``: N seeded strikes per condition, derived constants), its
  statistics per target and the objective; evaluations stored content-keyed in ``DIR/results``;
- :mod:`~rigtwin.pipeline.calibrate.search` — CMA-ES (the ``cma`` package) with restarts;
- :mod:`~rigtwin.pipeline.calibrate.analysis` — at the optimum: identifiability, which groups of
  targets pull against each other, refits without each group, bootstrap intervals;
- :mod:`~rigtwin.pipeline.calibrate.page` — ``index.html``, ``calibration.json``,
  ``calibrated.toml``;
- :mod:`~rigtwin.pipeline.calibrate.runner` — the driver; :mod:`~rigtwin.pipeline.calibrate.cli`
  — the command.

docs/calibration.md says what the calibrated twin reproduces of the paper and what it cannot.
"""
