"""Performance benchmarks of reachkit, each printing ratios against a reference
measured in the same process (Pinocchio called from Python)."""
