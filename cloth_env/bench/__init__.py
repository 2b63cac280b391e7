"""Benchmarks (not tests): each prints a markdown table and the command that produced it.

    python -m cloth_env.bench.kernel      # ns per spring-substep vs NumPy, 1 and 2 threads, compile time
    python -m cloth_env.bench.features    # cost of each optional scene feature; absent ones cost ≈ 0
    python -m cloth_env.bench.tearing     # strains under gravity, dragging, yanking; default tearing check

Every script takes ``--quick`` for a short run, and ``--md PATH`` to also write its output as
Markdown headed by the command line, UTC date, wall time and machine (``report.py``; accuracy and
stability write ``accuracy.md``/``stability.md`` in ``--out``). ``docs/results/regenerate.sh``
re-runs them for the documentation. Timings are medians over repeats measured side by side in one
run; on a shared machine only the ratios are meaningful.
"""
