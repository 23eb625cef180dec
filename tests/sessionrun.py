"""Helpers the session tests share: a small scheme, plans, `btfrig sim serve` as a
separate powered rig, running `btfrig session` as a subprocess, and reading back what
the synthetic camera wrote into each stored frame."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from btfrig.planning.plan_file import Plan, load_plan
from btfrig_sim.camera.dng import read_capture_info


def btfrig(*args: str) -> list[str]:
    return [sys.executable, "-m", "btfrig.cli", *map(str, args)]


def small_scheme(out_dir: Path, *, rings=((35.0, 3), (65.0, 2))) -> Path:
    """A user scheme of a few directions (docs/sampling-schemes.md)."""
    path = out_dir / "small-scheme.yaml"
    path.write_text(yaml.safe_dump({"name": "small", "rings": [{"theta": t, "phi_count": n} for t, n in rings]}))
    return path


def make_plan(rig_file: Path, scheme: str, out_dir: Path) -> tuple[Path, Plan]:
    plan_file = out_dir / "plan.yaml"
    subprocess.run(btfrig("plan", "--scheme", scheme, "--rig", rig_file, "--out", plan_file),
                   check=True, capture_output=True, text=True)
    return plan_file, load_plan(plan_file)


def rig_variant(rig_path: Path, out_dir: Path, name: str, **camera: object) -> Path:
    """The default rig with some camera settings changed."""
    data = yaml.safe_load(rig_path.read_text())
    data["name"] = data["name"] + "-" + name
    data["camera"].update(camera)
    out = out_dir / f"{name}-rig.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


class SimServe:
    """`btfrig sim serve` in its own process: a rig that stays powered while runners come and go."""

    def __init__(self, rig_file: Path, camera_dir: Path, *, firmware: Path | None = None, args: tuple = ()) -> None:
        which = ["--firmware", str(firmware)] if firmware else ["--twin"]
        self.proc = subprocess.Popen(btfrig("sim", "serve", *which, "--rig", rig_file, "--camera", camera_dir, *args),
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
        first = self.proc.stdout.readline().strip()
        assert first.startswith("serial: "), f"sim serve printed {first!r}"
        self.port = first.removeprefix("serial: ")
        self.events: list[dict] = []
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        for line in self.proc.stdout:
            if line.startswith("{"):
                self.events.append(json.loads(line))

    def of(self, kind: str) -> list[dict]:
        return [e for e in list(self.events) if e.get("ev") == kind]

    def control(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def __enter__(self) -> "SimServe":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def journal_lines(dataset: Path) -> int:
    try:
        return (dataset / "journal.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def check_complete_dataset(dataset: Path, plan: Plan, *, darks: int) -> dict:
    """Every capture exactly once, its frame the pose it was planned for, light on; darks
    with the light off; journal and manifest agree. Returns the manifest."""
    from btfrig.session import read_journal

    journal = read_journal(dataset / "journal.jsonl")
    manifest = yaml.safe_load((dataset / "dataset.yaml").read_text())
    assert manifest["format"] == "btfrig-dataset/1" and manifest["status"] == "complete"
    stored = {}
    for r in journal.records:
        if r["type"] == "invalidated":
            for key in r["shots"]:
                stored.pop(key, None)
        if r["type"] == "frame_stored":
            assert r["shot"] not in stored, f"{r['shot']} stored twice"
            stored[r["shot"]] = r
    assert [r["seq"] for r in journal.records] == list(range(len(journal.records)))
    caps = manifest["captures"]
    assert [c["index"] for c in caps] == [c.index for c in plan.captures]
    assert len(list((dataset / "raw").iterdir())) == len(plan.captures)
    assert len(list((dataset / "darks").iterdir())) == 2 * darks
    for entry, cap in zip(caps, plan.captures):
        rec = stored[f"capture:{cap.index}"]
        assert entry["status"] == "stored" and entry["frame"] == rec["file"] and entry["sha256"] == rec["sha256"]
        assert entry["achieved_steps"] == cap.steps
        info = read_capture_info(dataset / entry["frame"])["simulation"]
        assert info["light_on"] is True
        for joint, deg in cap.joint_deg.items():
            assert abs(info["joint_deg"][joint] - deg) < 1e-6, (cap.index, joint, info["joint_deg"], cap.joint_deg)
        assert not info.get("moved"), f"capture {cap.index}: the joints moved during the exposure"
    for d in manifest["darks"]:
        assert d["status"] == "stored"
        assert read_capture_info(dataset / d["frame"])["simulation"]["light_on"] is False
    return manifest


def wait_until(pred, timeout_s: float, what: str, poll_s: float = 0.01) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(poll_s)


def turntable_deg_from_the_rig(sim: SimServe, rig_path: Path) -> float:
    """What the operator reads off the turntable's scale: the twin's physical S3 position."""
    from btfrig.rig import load_rig

    joint = load_rig(rig_path).joints["S3"]
    start = len(sim.events)
    sim.control("status")
    wait_until(lambda: any(e.get("ev") == "ack" and "status" in e for e in sim.events[start:]), 30, "sim status")
    ack = next(e for e in sim.events[start:] if e.get("ev") == "ack" and "status" in e)
    return float(ack["status"]["steps"][joint.gcode_axis] / joint.steps_per_degree)


def stopped_for_the_turntable(dataset: Path) -> bool:
    from btfrig.session import read_journal

    records = read_journal(dataset / "journal.jsonl").records
    last_start = max(i for i, r in enumerate(records) if r["type"] == "start")
    return any(r["type"] == "fault" and r["code"] == "turntable_unknown" for r in records[last_start:])
