"""Control design on :mod:`swashlab.models`' plants, in pipeline order.

The sub-packages, each using only those above it: :mod:`.loop` (controller parameters, the
controlled loop, the thesis strategies), :mod:`.analysis` (metrics of one design or many),
:mod:`.optimise` (IPOPT, Optuna, robust multi-model), :mod:`.study` (study files and runs),
:mod:`.gaintable`, :mod:`.robustness` (sweeps, Lyapunov certificate), :mod:`.report` and
:mod:`.cli`; :mod:`.records` (JSON and atomic writes) is the base of them all.

The names below are what a script needs; they are imported on first use, so
``import swashlab.design`` stays light::

    from swashlab.design import Design, ControllerStructure, ControllerParameters, evaluate
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "BadInput",
    "BatchEvaluator",
    "ControllerParameters",
    "ControllerStructure",
    "Design",
    "Evaluation",
    "NotFound",
    "PlanChanged",
    "Strategy",
    "SwashlabError",
    "controlled_linear_model",
    "evaluate",
    "evaluate_strategies",
    "load_study",
    "run_study",
    "run_sweep",
    "strategies",
    "write_report",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "BadInput": "swashlab.models.errors",
        "NotFound": "swashlab.models.errors",
        "PlanChanged": "swashlab.models.errors",
        "SwashlabError": "swashlab.models.errors",
        "ControllerParameters": ".loop.controller",
        "ControllerStructure": ".loop.controller",
        "controlled_linear_model": ".loop.architecture",
        "Design": ".loop.design",
        "Strategy": ".loop.strategies",
        "strategies": ".loop.strategies",
        "Evaluation": ".analysis.evaluation",
        "evaluate": ".analysis.evaluation",
        "evaluate_strategies": ".analysis.evaluation",
        "BatchEvaluator": ".analysis.batch",
        "load_study": ".study.schema",
        "run_study": ".study.run",
        "run_sweep": ".robustness.sweep",
        "write_report": ".report",
    },
)
