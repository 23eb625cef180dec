"""Plans the daemon made: planned from a scheme and the daemon's rig file, kept in
``DATA/plans/<id>.yaml`` so a session (and a restarted daemon) can find them.

A scheme comes by name (a product, or LIGHT:VIEW of named schemes) or in the request
(`schemes`, each the body of a scheme file). Nothing a client sends is ever taken for a
path: the daemon's working directory is not the client's, and a file there (a secret, a
FIFO that never ends) must not be read, echoed in an error, or wait for.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Mapping
from pathlib import Path

from btfrig.errors import ConfigError
from btfrig.planning import schemes
from btfrig.rig import Rig


class PlanStore:
    def __init__(self, folder: Path, rig: Rig) -> None:
        self.folder = folder
        self.rig = rig
        self._lock = threading.Lock()  # planning `full` takes seconds: one at a time

    def plan_id(self, scheme: str, policy: str, sent: Mapping[str, dict] | None = None) -> str:
        bodies = json.dumps(sent or {}, sort_keys=True, separators=(",", ":"))
        digest = hashlib.sha256(f"{self.rig.sha256}\0{scheme}\0{policy}\0{bodies}".encode()).hexdigest()
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in scheme)
        return f"{safe}-{policy}-{digest[:10]}"

    def path(self, plan_id: str) -> Path:
        return self.folder / f"{plan_id}.yaml"

    def create(self, scheme: str, policy: str, sent: Mapping[str, schemes.SchemeFile] | None = None):
        """Plan (or find the plan already made for the same rig, scheme, policy and sent
        schemes). ConfigError for a scheme that is neither named nor sent."""
        from btfrig.planning.plan_file import save_plan
        from btfrig.planning.planner import build_plan

        sent = dict(sent or {})
        product = resolve_product(scheme, sent)  # before the lock: it reads no file, it cannot hang
        plan_id = self.plan_id(scheme, policy, {k: v.model_dump(mode="json") for k, v in sent.items()})
        with self._lock:
            existing = self.path(plan_id)
            if existing.exists():
                return plan_id, self.load(plan_id)
            plan = build_plan(self.rig, product, policy)
            self.folder.mkdir(parents=True, exist_ok=True)
            save_plan(plan, existing)
            return plan_id, plan

    def load(self, plan_id: str):
        from btfrig.planning.plan_file import load_plan

        path = self.path(plan_id)
        if not path.is_file():
            raise KeyError(plan_id)
        return load_plan(path)

    def ids(self) -> list[str]:
        if not self.folder.is_dir():
            return []
        return sorted(p.stem for p in self.folder.glob("*.yaml"))

    def preview_png(self, plan_id: str) -> bytes:
        from btfrig.planning.plan_plot import plot_plan

        plan = self.load(plan_id)
        out = self.folder / f".{plan_id}.png"
        if not out.exists():
            plot_plan(plan, out)
        return out.read_bytes()


def resolve_product(scheme: str, sent: Mapping[str, schemes.SchemeFile]) -> schemes.Product:
    """`scheme` resolved from the named schemes and the `sent` ones only, never from disk."""
    for name in sent:
        if name in schemes.RINGS or name in schemes.PRODUCTS:
            raise ConfigError(f"schemes.{name}: {name!r} is a named scheme already; send yours under another name")
    used = set(scheme.split(":")) if ":" in scheme else {scheme}
    for name in sent:
        if name not in used:
            raise ConfigError(f"schemes.{name}: scheme {scheme!r} does not use it (write LIGHT:VIEW with its name)")
    defined = {name: schemes.scheme_from_model(body, source=f"schemes.{name}") for name, body in sent.items()}
    return schemes.product(scheme, files=False, defined=defined)


def plan_captures(plan) -> list[dict]:
    """Each capture's achieved light and view directions (θ, φ in degrees) and steps."""
    return [{"index": c.index, "light": (c.achieved.theta_i, c.achieved.phi_i),
             "view": (c.achieved.theta_o, c.achieved.phi_o), "steps": dict(c.steps)}
            for c in plan.captures]
