"""CAN bridge to the six Unitek BAMOCAR-D3 inverters of the WMDS.

Codec, DBC file and python-can bus handling.
"""
