"""Bench calibration: GRBL CNC driver, grid plan, acquisition, fit, export, report.

May import: ``orvs``, ``link_budget``. Nothing imports it but the CLI.
"""
