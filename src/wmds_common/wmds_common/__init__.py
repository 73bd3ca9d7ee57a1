"""Shared plumbing of the WMDS nodes.

Parameter specs, the vehicle profile, heartbeat and diagnostics, process and test helpers.
"""
