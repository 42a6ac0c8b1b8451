"""The controlled loop, first stage of the pipeline: what a design is, before any metric.

:mod:`.controller` (the control structure and its parameter vector), :mod:`.architecture` (the
plant with the chapter-4 control hardware closed around it, as a CasADi linear model),
:mod:`.design` (:class:`Design`: plant kind, parameters, structure, values) and
:mod:`.strategies` (the thesis's table 4.1; :func:`swashlab.design.strategies` builds them).
Uses only :mod:`swashlab.models`.
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "DESIGN_ALIASES",
    "FEEDBACK_RATIOS",
    "SCA_VARIANTS",
    "ControllerParameters",
    "ControllerStructure",
    "Design",
    "Strategy",
    "controlled_linear_model",
    "controlled_system",
    "controller_parameter_info",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "DESIGN_ALIASES": ".controller",
        "ControllerParameters": ".controller",
        "ControllerStructure": ".controller",
        "controller_parameter_info": ".controller",
        "controlled_linear_model": ".architecture",
        "controlled_system": ".architecture",
        "Design": ".design",
        "FEEDBACK_RATIOS": ".strategies",
        "SCA_VARIANTS": ".strategies",
        "Strategy": ".strategies",
    },
)
