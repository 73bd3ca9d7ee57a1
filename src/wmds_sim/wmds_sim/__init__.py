"""Simulated plant of the WMDS.

Base dynamics, lifting brake, BAMOCAR-D3 and relay-module emulation on the CAN bus.
"""
