import sys

from swashlab.design.cli import main

sys.exit(main())
