"""One module per REST resource; each `router(...)` takes the read and write guards."""
