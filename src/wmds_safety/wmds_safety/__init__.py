"""Safety watchdog of the WMDS.

Heartbeat supervision, predictive geofence, clamp relay drivers, arming.
"""
