"""``python -m cdsm_ros.cli``: the same as the ``cdsm`` command."""

import sys

from cdsm_ros.cli import main

sys.exit(main())
