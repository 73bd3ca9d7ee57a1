"""Vehicle input (manoeuvres, log replay) and the motion cueing algorithm of the WMDS."""
