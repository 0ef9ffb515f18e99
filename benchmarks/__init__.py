"""The benchmark suite: one module per experiment, each run from the repository root with
``python -m benchmarks.NAME`` (``--help`` lists its options), writing its result files to
``benchmarks/results/``. The shared plumbing lives in :mod:`benchmarks._common` (arguments, tables, result
files, job cache) and :mod:`benchmarks._jobs` (running the jobs here or as Ray tasks). Not installed with
the package: it needs a checkout.
"""
