"""`python -m reachkit.benchmarks [--quick]`, the same as `reachkit bench`."""

from .runner import main

raise SystemExit(main())
