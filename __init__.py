"""LT-Mem: volatility-aware, object-level lifelong memory for robots.

The package root is the repository root: `ltmem.memory` is the pure reasoning core,
`ltmem.store` the persistent Tri-Memory, `ltmem.tools` / `ltmem.server` the query side,
`ltmem.perception` the (heavy) perception layer and `ltmem.evals` the benchmark.
"""

__version__ = "0.1.0"
