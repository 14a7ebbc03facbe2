"""``rigtwin sweep``: search damping-profile designs for the smallest ``Cvr`` (paper §V, eq. 9).

The grid (:mod:`.grid`), the evaluation of a chunk of designs (:mod:`.evaluate`), the result
store (:mod:`.store`), the back-ends (:mod:`.executors`), the driver (:mod:`.runner`), the
feasibility under the force limit, the optimum with its bootstrap interval, the designs
indistinguishable from it and the Pareto front (:mod:`.analysis`), the page (:mod:`.page`) and
the command line (:mod:`.cli`).
"""
