"""Speed of reflectfilter: per-stage timings, an Open3D-built reference, cold start, batches.

Run ``python -m benchmarks`` from the repository root (or ``reflectfilter bench`` from a
checkout); ``--help`` lists the options, ``--json PATH`` writes every figure as JSON.
"""
