"""``python -m benchmarks``: run the benchmarks, print the table, write bench.json."""

import sys

from benchmarks.driver import main

sys.exit(main())
