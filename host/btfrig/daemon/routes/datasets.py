"""Datasets in --data: list, manifest, a frame (the RAW as stored) or its thumbnail by capture."""

from __future__ import annotations

import json

from fastapi import APIRouter, Request, Response
from fastapi.responses import FileResponse

from btfrig.session.dataset import Dataset

from ..files import check_name, inside
from ..models import DatasetInfo
from ..errors import NotFound
from ..thumbnails import thumbnail_jpeg

MISSING = {404: {"description": "no such dataset, capture or file"}}


def _manifest(request: Request, dataset_id: str) -> dict:
    root = request.app.state.daemon.data_dir
    path = inside(root, check_name(dataset_id), "dataset.yaml")
    try:
        return json.loads(path.read_text())  # JSON layout (any YAML reader reads it too)
    except ValueError:
        import yaml

        return yaml.safe_load(path.read_text())


def _frame_path(request: Request, dataset_id: str, capture: int):
    """The frame stored for `capture`, as the journal says now (its replay, as resume and
    processing read it), not as the manifest said when last rewritten: the manifest is
    rewritten every few seconds while a session runs, and a frame stored since would 404."""
    root = request.app.state.daemon.data_dir
    journal = inside(root, check_name(dataset_id), "journal.jsonl")
    stored = Dataset(journal.parent).state().stored.get(f"capture:{capture}")
    if stored is None or not stored.get("file"):
        raise NotFound(f"capture {capture} of {dataset_id} has no stored frame")
    return inside(root, dataset_id, *str(stored["file"]).split("/"))


def router(read) -> APIRouter:
    r = APIRouter(tags=["datasets"], dependencies=read)

    @r.get("", response_model=list[DatasetInfo])
    def list_datasets(request: Request) -> list[dict]:
        out = []
        for root in request.app.state.daemon.datasets():
            try:
                m = _manifest(request, root.name)
            except Exception:  # noqa: BLE001 - a dataset whose manifest is not written yet
                m = {}
            out.append({"id": root.name, "status": m.get("status", "new"),
                        "captures": len(m.get("captures", [])), "frames": int(m.get("captures_stored", 0))})
        return out

    @r.get("/{dataset_id}/manifest", response_model=dict, responses=MISSING)
    def manifest(dataset_id: str, request: Request) -> dict:
        return _manifest(request, dataset_id)

    @r.get("/{dataset_id}/frames/{capture}", response_class=FileResponse, responses=MISSING)
    def frame(dataset_id: str, capture: int, request: Request) -> FileResponse:
        path = _frame_path(request, dataset_id, capture)
        return FileResponse(str(path), media_type="image/x-adobe-dng", filename=path.name)

    @r.get("/{dataset_id}/frames/{capture}/thumbnail.jpg", response_class=Response, responses=MISSING)
    def thumbnail(dataset_id: str, capture: int, request: Request) -> Response:
        path = _frame_path(request, dataset_id, capture)
        return Response(thumbnail_jpeg(path), media_type="image/jpeg")

    @r.get("/{dataset_id}/files/{name:path}", response_class=FileResponse, responses=MISSING)
    def file(dataset_id: str, name: str, request: Request) -> FileResponse:
        """Any file of the dataset (the journal, an export, a texture), only from inside --data."""
        path = inside(request.app.state.daemon.data_dir, check_name(dataset_id), *name.split("/"))
        return FileResponse(str(path))

    return r
