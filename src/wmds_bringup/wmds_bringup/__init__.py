"""Bring-up of the WMDS graph.

The wmds command (run, analyze, report, bench), session recorder, reports.
"""
