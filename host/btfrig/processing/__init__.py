"""From RAW frames to a registered BTF database (docs/processing.md)."""
