"""Talking to the rig's firmware: Marlin's line protocol, the serial link, and a plan as G-code."""
