"""Sampling studies run by the daemon: `btfrig study` on a dataset of --data, in a thread.

One study at a time (it keeps both cores busy for most of a minute), beside whatever the
rig does: a study reads a processed dataset and never touches the board. Its report goes
to DATA/studies/ID/ (the folder `btfrig plan --from-study` takes); its progress goes to
the event stream as `study_progress` events, and its end as `study_ended`.
"""

from __future__ import annotations

import re
import threading
from datetime import datetime, timezone
from pathlib import Path

from btfrig.errors import BtfrigError

from .event_hub import EventHub

ACTIVE = ("running",)
STUDY_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


class Studies:
    def __init__(self, *, data_dir: Path, hub: EventHub) -> None:
        self.data_dir = Path(data_dir)
        self.root = self.data_dir / "studies"
        self.hub = hub
        self._lock = threading.Lock()
        self._states: dict[str, dict] = {}
        self._thread: threading.Thread | None = None

    def running(self) -> str | None:
        return next((k for k, s in self._states.items() if s["state"] in ACTIVE), None)

    def start(self, dataset: str, *, name: str | None = None, scene: str = "sphere",
              resolution: tuple[int, int] | None = None, threshold: float | None = None) -> dict:
        from .errors import BadField, Conflict, NotFound

        with self._lock:
            if self.running():
                raise Conflict(f"study {self.running()} is running: one at a time")
            source = self.data_dir / dataset
            if not (source / "textures.zarr").is_dir():
                raise NotFound(f"no processed dataset {dataset!r} in {self.data_dir} (its textures.zarr is missing)")
            name = name or f"{dataset}-{datetime.now(timezone.utc).strftime('%Y%m%d-%H%M%S')}"
            if not STUDY_ID.match(name):
                raise BadField("name", f"{name!r}: letters, digits, '.', '_' and '-' only, at most 100")
            out = self.root / name
            if out.exists() or name in self._states:
                raise Conflict(f"study {name!r} exists already: choose another name")
            self.root.mkdir(parents=True, exist_ok=True)
            state = {"id": name, "dataset": dataset, "state": "running", "step": "starting", "done": 0, "total": None,
                     "chosen": None, "error": None, "report": None}
            self._states[name] = state
            self._thread = threading.Thread(target=self._run, args=(state, source, out, scene, resolution, threshold),
                                            name="study", daemon=True)
            self._thread.start()
            return dict(state)

    def _run(self, state: dict, source: Path, out: Path, scene: str, resolution, threshold) -> None:
        from btfrig.study import DEFAULT_THRESHOLD, run_study

        def progress(step: str, done: int, total: int) -> None:
            state.update(step=step, done=done, total=total)
            self.hub.publish({"type": "study_progress", "study": state["id"], "step": step, "done": done, "total": total})

        try:
            chosen_scene = _scene(scene, resolution)
            result = run_study(source, scene=chosen_scene, out=out, progress=progress,
                               threshold=DEFAULT_THRESHOLD if threshold is None else threshold)
            state.update(state="done", chosen=result.chosen, report=f"/api/studies/{state['id']}/files/index.html")
        except BtfrigError as exc:
            state.update(state="failed", error=" ".join(str(exc).split()))
        except Exception as exc:  # a bug of ours: the study failed, the daemon lives on
            state.update(state="failed", error=f"{type(exc).__name__}: {' '.join(str(exc).split())}")
        finally:
            self.hub.publish({"type": "study_ended", "study": state["id"], "state": state["state"],
                              "chosen": state["chosen"], "error": state["error"]})

    def state(self, study_id: str) -> dict:
        from .errors import NotFound

        if study_id in self._states:
            return dict(self._states[study_id])
        if (self.root / study_id / "report.json").is_file():  # a study of an earlier daemon's life
            report = self.report(study_id)
            return {"id": study_id, "dataset": Path(report["dataset"]).name, "state": "done", "step": "done",
                    "done": None, "total": None, "chosen": report["chosen"]["name"], "error": None,
                    "report": f"/api/studies/{study_id}/files/index.html"}
        raise NotFound(f"no study {study_id!r} in this daemon")

    def report(self, study_id: str) -> dict:
        from btfrig.study.report import load_report

        from .errors import NotFound

        folder = self.root / study_id
        if not (folder / "report.json").is_file():
            raise NotFound(f"study {study_id!r} has no report (yet)")
        return load_report(folder)

    def listing(self) -> list[dict]:
        ids = set(self._states) | {p.parent.name for p in self.root.glob("*/report.json")}
        return [self.state(i) for i in sorted(ids)]

    def wait(self, timeout_s: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout_s)


def _scene(shape: str, resolution):
    from btfrig.render.scene import Scene

    scene = Scene.patch() if shape == "patch" else Scene.sphere()
    if resolution is not None:
        scene = scene.model_copy(update={"resolution": tuple(resolution)})
    return scene
