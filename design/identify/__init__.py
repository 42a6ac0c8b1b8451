"""Identification of plant parameters from bench data (``swashlab identify``).

:mod:`.data` reads Bode points and time logs, :mod:`.spec` the identification file,
:mod:`.additions` the lags the physics lacks, :mod:`.response` a structure's bench response,
:mod:`.fit` the frequency-domain least squares, :mod:`.time_domain` the multiple-shooting fit of
a log, :mod:`.design_of_experiments` the next bench tests, :mod:`.run` the whole run and
:mod:`.record`/:mod:`.report` its outputs. Uses ``models`` and ``design.records`` only.
"""

__all__: list[str] = []
