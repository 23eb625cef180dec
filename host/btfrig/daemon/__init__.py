"""The daemon: one rig, one session at a time, a REST API for the lab PC and a live page
for the technician (`btfrig serve`). Nothing else in btfrig imports this package.

- `service.Daemon`: owns the device, the plans, the session (a `btfrig.session.RunEngine`)
  and the event hub;
- `app.create_app`: the FastAPI application (REST under /api, the page at /);
- `client.DaemonClient`: a small client for lab scripts.
"""
