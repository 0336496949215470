"""Reference problems for tests and benchmarks (a conformance kit grows here)."""
