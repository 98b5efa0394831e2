"""`python -m ramf`: the `ramf` command, for an environment whose scripts are not on PATH."""

import sys

from ramf.cli import main

sys.exit(main())
