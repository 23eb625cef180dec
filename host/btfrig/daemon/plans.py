"""Plans the daemon made: planned from a scheme and the daemon's rig file, kept in
``DATA/plans/<id>.yaml`` so a session (and a restarted daemon) can find them."""

from __future__ import annotations

import hashlib
import threading
from pathlib import Path

from btfrig.rig import Rig


class PlanStore:
    def __init__(self, folder: Path, rig: Rig) -> None:
        self.folder = folder
        self.rig = rig
        self._lock = threading.Lock()  # planning `full` takes seconds: one at a time

    def plan_id(self, scheme: str, policy: str) -> str:
        digest = hashlib.sha256(f"{self.rig.sha256}\0{scheme}\0{policy}".encode()).hexdigest()
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in scheme)
        return f"{safe}-{policy}-{digest[:10]}"

    def path(self, plan_id: str) -> Path:
        return self.folder / f"{plan_id}.yaml"

    def create(self, scheme: str, policy: str):
        """Plan (or find the plan already made for the same rig, scheme and policy)."""
        from btfrig.planning.plan_file import save_plan
        from btfrig.planning.planner import build_plan

        plan_id = self.plan_id(scheme, policy)
        with self._lock:
            existing = self.path(plan_id)
            if existing.exists():
                return plan_id, self.load(plan_id)
            plan = build_plan(self.rig, scheme, policy)  # ConfigError for a bad scheme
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


def plan_captures(plan) -> list[dict]:
    """Each capture's achieved light and view directions (θ, φ in degrees) and steps."""
    return [{"index": c.index, "light": (c.achieved.theta_i, c.achieved.phi_i),
             "view": (c.achieved.theta_o, c.achieved.phi_o), "steps": dict(c.steps)}
            for c in plan.captures]
