"""Reproductions of the seeds' published experiments, as library functions that return rows,
results and pages:

- :mod:`lp.experiments.breuers`: seed 000 §2.8 (Tables 5-7);
- :mod:`lp.experiments.zhou`: seed 002 §4.2 C (Tables 4-11).

Their command line, ``lp reproduce NAME`` (options, printing, writing), is :mod:`lp.cli.reproduce`.
"""
