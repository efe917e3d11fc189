"""``python -m shoal.launch.cli``: how the launcher starts its children (same as ``shoal``)."""

import sys

from shoal.launch.cli import main

sys.exit(main())
