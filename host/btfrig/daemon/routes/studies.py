"""Sampling studies: start one on a processed dataset, follow it, read its report and images."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field

from ..files import check_name, inside

CONFLICT = {409: {"description": "a study is running, or one of that name exists"}}
MISSING = {404: {"description": "no such dataset, study or report file"}}


class StudyRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    dataset: Annotated[str, Field(min_length=1, max_length=128, description="a processed dataset of --data")]
    name: Annotated[str | None, Field(max_length=100, description="the study's id (default DATASET-TIME)")] = None
    scene: Literal["sphere", "patch"] = "sphere"
    resolution: Annotated[tuple[Annotated[int, Field(ge=256, le=3840)], Annotated[int, Field(ge=256, le=2160)]] | None,
                          Field(description="frame (width, height); default the scene's 1920 × 1080")] = None
    threshold: Annotated[float | None, Field(gt=0, lt=1, description="largest VDP share (default 0.01)")] = None


class StudyState(BaseModel):
    id: str
    dataset: str
    state: Literal["running", "done", "failed"]
    step: str
    done: int | None
    total: int | None
    chosen: str | None
    error: str | None
    report: str | None = Field(description="the report page's URL once done")


def router(read, write) -> APIRouter:
    r = APIRouter(tags=["studies"])

    @r.post("", response_model=StudyState, status_code=201, dependencies=write, responses={**CONFLICT, **MISSING})
    def start(body: StudyRequest, request: Request) -> dict:
        return request.app.state.studies.start(check_name(body.dataset), name=body.name, scene=body.scene,
                                               resolution=body.resolution, threshold=body.threshold)

    @r.get("", response_model=list[StudyState], dependencies=read)
    def listing(request: Request) -> list[dict]:
        return request.app.state.studies.listing()

    @r.get("/{study_id}", response_model=StudyState, dependencies=read, responses=MISSING)
    def state(study_id: str, request: Request) -> dict:
        return request.app.state.studies.state(check_name(study_id, "study"))

    @r.get("/{study_id}/report", response_model=dict, dependencies=read, responses=MISSING)
    def report(study_id: str, request: Request) -> dict:
        """report.json: the figures of every database, the chosen one, the image names."""
        return request.app.state.studies.report(check_name(study_id, "study"))

    @r.get("/{study_id}/files/{name}", response_class=FileResponse, dependencies=read, responses=MISSING)
    def file(study_id: str, name: str, request: Request) -> FileResponse:
        """A file of the report: index.html, report.json, render-*.png, vdp-*.png."""
        studies = request.app.state.studies
        path = inside(studies.root, check_name(study_id, "study"), check_name(name, "file"))
        return FileResponse(str(path))

    return r
