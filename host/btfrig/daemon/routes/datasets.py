"""Datasets in --data: list, manifest, a frame (the RAW as stored) or its thumbnail by capture."""

from __future__ import annotations

import json

from fastapi import APIRouter, Request, Response
from fastapi.responses import FileResponse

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
    manifest = _manifest(request, dataset_id)
    for entry in manifest.get("captures", []):
        if entry.get("index") == capture:
            if not entry.get("frame"):
                raise NotFound(f"capture {capture} of {dataset_id} has no stored frame yet")
            return inside(request.app.state.daemon.data_dir, dataset_id, *str(entry["frame"]).split("/"))
    raise NotFound(f"dataset {dataset_id} has no capture {capture}")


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
