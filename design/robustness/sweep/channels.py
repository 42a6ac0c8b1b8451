"""The per-channel metric keys of the sweep's ``<output>.<key>`` columns.

The modal evaluation behind them is :mod:`swashlab.design.analysis.modal` and
:func:`swashlab.design.analysis.batch_metrics.channel_metrics`.
"""

from __future__ import annotations

from swashlab.design.analysis.registry import REGISTRY

__all__ = ["CHANNEL_KEYS"]

CHANNEL_KEYS = REGISTRY.channel_keys
"""The per-channel metric keys (``<output>.<key>`` columns)."""
