"""Flight validation: log readers, time alignment, geometry, passes, error bands,
report, and the reference attitude estimator.

May import: ``orvs``, ``link_budget``. Nothing imports it but the CLI.
"""
