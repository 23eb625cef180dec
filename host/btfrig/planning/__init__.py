"""From a sampling scheme to a plan file: directions, joint angles, integer steps, order, time.

Pure computation on the rig description; nothing here talks to the rig (see docs/architecture.md).
"""
