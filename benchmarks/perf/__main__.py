"""``python -m benchmarks.perf``: the same as ``recursive-crowd-bench perf``."""

from .command import main

raise SystemExit(main())
