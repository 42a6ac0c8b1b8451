"""``python -m swashlab.design.cli``: the ``swashlab`` command."""

import sys

from swashlab.design.cli import main

__all__: list[str] = []

sys.exit(main())
