"""A dataset directory, and what its journal says has been done.

Layout (docs/sessions.md):

    DATASET/
      dataset.yaml    manifest, derived from the journal (btfrig.session.manifest)
      journal.jsonl   the truth (btfrig.session.journal)
      rig.yaml        the rig file, byte for byte as the session ran with it
      plan.yaml       the plan, byte for byte
      raw/            capture frames exactly as the camera wrote them
      darks/          dark frames (light off, same exposure), start-K and end-K
      incoming/       frames that arrived and are not yet matched (the simulator's camera folder)
      rejected/       files that were not a good frame of their capture (kept, never deleted)

A *shot* is one photograph the session must end up with: the start darks, every
capture of the plan, the end darks. `Dataset.state()` is the journal replayed
(btfrig.session.replay): what is stored, what is pending and to retake, where the
joints are known to stand; `Dataset.summary()` its counts.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from btfrig.atomic_file import write_atomic
from btfrig.errors import BtfrigError
from btfrig.planning.plan_file import Plan, load_plan
from btfrig.rig import Rig, load_rig

from .journal import Journal, read_journal
from .replay import OWED_REASONS, SessionState, Summary, replay, summarize  # noqa: F401 (the dataset's state)

DATASET_FORMAT = "btfrig-dataset/1"


class DatasetError(BtfrigError):
    """A dataset directory that is missing, not a dataset, or not this session's."""


@dataclass(frozen=True)
class Shot:
    """One photograph the dataset needs."""

    key: str  # "dark:start:0", "capture:17", "dark:end:1"
    kind: str  # "capture" or "dark"
    capture: int | None  # the plan's capture index (None for darks)
    steps: dict[str, int]  # the pose, by joint id
    light: bool
    store_as: str  # path in the dataset without the suffix: raw/capture-00017, darks/start-0


def plan_shots(plan: Plan, *, darks: int) -> list[Shot]:
    """The session's shots in order: `darks` at the start pose, the captures, `darks` at the last pose."""
    shots = [Shot(f"dark:start:{k}", "dark", None, dict(plan.start_steps), False, f"darks/start-{k}")
             for k in range(darks)]
    shots += [Shot(f"capture:{c.index}", "capture", c.index, dict(c.steps), True, f"raw/capture-{c.index:05d}")
              for c in plan.captures]
    last = plan.captures[-1].steps if plan.captures else plan.start_steps
    shots += [Shot(f"dark:end:{k}", "dark", None, dict(last), False, f"darks/end-{k}") for k in range(darks)]
    return shots


class Dataset:
    """A dataset directory (see the module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.journal_path = self.root / "journal.jsonl"
        self.manifest_path = self.root / "dataset.yaml"
        self.rig_path = self.root / "rig.yaml"
        self.plan_path = self.root / "plan.yaml"
        self.raw = self.root / "raw"
        self.darks = self.root / "darks"
        self.incoming = self.root / "incoming"
        self.rejected = self.root / "rejected"

    # ------------------------------------------------------------------ create / open
    @classmethod
    def create(cls, root: str | Path, *, plan_file: str | Path, rig_file: str | Path) -> "Dataset":
        """A new dataset for `plan_file` on `rig_file`; refuses a folder that holds a session."""
        ds = cls(root)
        if ds.journal_path.exists():
            raise DatasetError(f"{ds.root} already holds a session (journal.jsonl): "
                               f"`btfrig session resume {ds.root}` continues it; choose another --out for a new one")
        if ds.root.exists() and any(p.name != "incoming" for p in ds.root.iterdir()):
            raise DatasetError(f"{ds.root} is not empty: a new session needs an empty or new folder")
        rig = load_rig(rig_file)
        plan = load_plan(plan_file)
        plan.check_rig(rig)
        try:
            for folder in (ds.root, ds.raw, ds.darks, ds.incoming, ds.rejected):
                folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise DatasetError(f"{ds.root}: cannot create the dataset folder: {exc.strerror or exc}") from None
        write_atomic(ds.rig_path, Path(rig_file).read_bytes())
        write_atomic(ds.plan_path, Path(plan_file).read_bytes())
        return ds

    @classmethod
    def open(cls, root: str | Path) -> "Dataset":
        ds = cls(root)
        if not ds.root.is_dir():
            raise DatasetError(f"{ds.root}: no such dataset folder")
        for needed in (ds.journal_path, ds.rig_path, ds.plan_path):
            if not needed.exists():
                raise DatasetError(f"{ds.root}: not a btfrig dataset ({needed.name} is missing)")
        for folder in (ds.raw, ds.darks, ds.incoming, ds.rejected):
            folder.mkdir(exist_ok=True)
        return ds

    def load(self) -> tuple[Rig, Plan]:
        """The rig file and plan the session runs with (its own copies)."""
        rig = load_rig(self.rig_path)
        plan = load_plan(self.plan_path)
        plan.check_rig(rig)
        return rig, plan

    def records(self) -> list[dict]:
        return read_journal(self.journal_path).records

    def state(self) -> SessionState:
        """The journal replayed (btfrig.session.replay.replay)."""
        return replay(self.records())

    def summary(self, state: SessionState | None = None) -> Summary:
        """The counts every reader shows (btfrig.session.replay.summarize) over this
        session's shots; `state` if given, else the journal's."""
        state = state if state is not None else self.state()
        _, plan = self.load()
        return summarize(state, [shot.key for shot in plan_shots(plan, darks=state.darks)])

    def open_journal(self) -> Journal:
        return Journal(self.journal_path)

    # ------------------------------------------------------------------ files
    def file_sha256(self, name: str) -> str:
        return hashlib.sha256((self.root / name).read_bytes()).hexdigest()

    def store(self, src: Path, relative: str) -> Path:
        """Moves a checked frame to `relative` (+ its suffix) inside the dataset, durably.

        A rename when `src` is on the dataset's disk, else copy, fsync, rename. The
        folder is fsynced, so the file is there after a power cut before the journal
        says so.
        """
        dest = self.root / (relative + src.suffix.lower())
        _move_durably(src, dest)
        return dest

    def reject(self, src: Path, reason: str) -> Path:
        """Moves a file that is not a good frame into rejected/ (never deleted)."""
        stem = f"{reason}-{src.name}"
        dest = self.rejected / stem
        n = 1
        while dest.exists():
            dest = self.rejected / f"{reason}-{n}-{src.name}"
            n += 1
        _move_durably(src, dest)
        return dest


def _move_durably(src: Path, dest: Path) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.replace(src, dest)
    except OSError as exc:
        if exc.errno != 18:  # EXDEV: another disk
            raise
        tmp = dest.with_name(f".{dest.name}.part")
        with open(src, "rb") as fin, open(tmp, "wb") as fout:
            shutil.copyfileobj(fin, fout, 1 << 20)
            fout.flush()
            os.fsync(fout.fileno())
        os.replace(tmp, dest)
        os.unlink(src)
    fd = os.open(dest.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
