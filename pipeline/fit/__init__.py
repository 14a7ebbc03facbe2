"""Fitting the twin to hardware logs (``rigtwin identify``) and replaying them (``rigtwin replay``).

Identification, by job: :mod:`.parameters` (what can be fitted, ``--params``), :mod:`.problem`
(the logs cut into collision windows), :mod:`.evaluator` (residuals, Jacobian, the worker pool),
:mod:`.intervals` (covariance and identifiability), :mod:`.validation` (held-out scores, the
alignment per log), :mod:`.result` (what a fit found), :mod:`.outputs` (identification.json,
identified.toml), :mod:`.page` (the fit page) and :mod:`.identify` (``fit``, ``identify``).
:mod:`.driver` is the twin run over a span of a log that both identification and
:mod:`.replay` use. The command lines are :mod:`.identify_cli` and :mod:`.replay_cli`.
"""
