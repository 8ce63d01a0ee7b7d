"""``python -m benchmarks``: the speed-against-error report (see :mod:`benchmarks.run`)."""
import sys

from benchmarks.run import main

sys.exit(main())
