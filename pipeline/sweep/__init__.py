"""``rigtwin sweep``: search damping-profile designs for the smallest ``Cvr`` (paper §V, eq. 9).

The grid (:mod:`.grid`), the evaluation of a chunk of designs (:mod:`.evaluate`), the result
store (:mod:`.store`), the back-ends (:mod:`.executors`), the driver (:mod:`.runner`), the
optimum and the Pareto front (:mod:`.analysis`), the page (:mod:`.page`) and the command line
(:mod:`.cli`).
"""
