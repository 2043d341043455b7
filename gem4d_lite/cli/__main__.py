"""`python -m gem4d_lite.cli ...`: the command line, as the `gem4d-lite` console script runs it."""

import sys

from gem4d_lite.cli import main

sys.exit(main())
