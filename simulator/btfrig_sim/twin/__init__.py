"""The Python twin of the rig and its firmware (docs/firmware-protocol.md, docs/simulator.md)."""

from .machine import FirmwareTwin

__all__ = ["FirmwareTwin"]
