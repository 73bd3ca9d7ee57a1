"""Motion control of the WMDS.

Wheel loads, force distribution, steer and slip, PI loop, power model.
"""
