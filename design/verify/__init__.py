"""Design verification on the nonlinear rig (layer between robustness and report).

:mod:`.nonlinear` checks one design in the time domain; :mod:`.sources` finds the design to
check from a study file, a result directory or ``--design`` values.
"""

from swashlab.design.verify.nonlinear import Check, LargeSignal, Verification, verify_design

__all__ = ["Check", "LargeSignal", "Verification", "verify_design"]
