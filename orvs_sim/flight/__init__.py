"""Synthetic validation flights: the beacon sensor, an attitude estimate with
known error, GPS, and real .tlog writers (``orvs sim flight``).

May import: ``orvs``, ``link_budget``, ``orvs_sim.aircraft`` (the one truth
simulator). Truth goes to a sidecar (truth.npz, truth.json) for the tests.
"""
