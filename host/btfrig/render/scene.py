"""A scene: the surface, the camera, the point light and how the fabric lies on it.

Two surfaces (docs/render.md, "Scenes"):

* ``sphere`` -- the thesis's section of a sphere (Azari 2018, §5.2, table 5.1): the cap
  of a sphere of `radius` about the direction to the camera, `section_deg` wide, so the
  view elevations stay inside those a BTF holds (75° at most);
* ``patch`` -- a flat square of side 2·`radius` in the plane z = 0 seen in perspective.

The fabric's x axis follows the surface's u direction turned by `orientation_deg` about
the normal; `texture_scale` is texels per scene unit, by default one texel about one
pixel at the image's centre, so that a change of resolution shows at all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from btfrig.config_yaml import parse_yaml, read_bytes, validation_message, yaml_key_lines
from btfrig.errors import ConfigError

Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec3 = tuple[Finite, Finite, Finite]
MAX_SIDE = 8192  # pixels: 8K; the renderer's memory grows with the pixel count


class Scene(BaseModel):
    """A scene to render a BTF in (all lengths in one unit, the sphere's radius by default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    shape: Literal["sphere", "patch"] = "sphere"
    resolution: tuple[Annotated[int, Field(ge=8, le=MAX_SIDE)], Annotated[int, Field(ge=8, le=MAX_SIDE)]] = (1920, 1080)
    camera: Vec3 = (0.0, 0.0, 4.0)
    look_at: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_deg: Annotated[float, Field(gt=1, lt=170)] = 32.0
    light: Vec3 = (-2.0, 2.0, 4.0)
    light_intensity: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 1.0
    radius: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 1.0
    section_deg: Annotated[float, Field(gt=0, le=90)] = 60.0
    texture_scale: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    orientation_deg: Finite = 0.0

    @model_validator(mode="after")
    def _camera_outside(self) -> "Scene":
        import numpy as np

        cam, look, up = (np.asarray(v, float) for v in (self.camera, self.look_at, self.up))
        forward = look - cam
        if np.linalg.norm(forward) < 1e-9:
            raise ValueError("camera and look_at are the same point")
        if np.linalg.norm(np.cross(forward, up)) < 1e-9 * np.linalg.norm(forward) * max(np.linalg.norm(up), 1e-300):
            raise ValueError("up is parallel to the viewing direction (or zero)")
        if self.shape == "sphere" and np.linalg.norm(cam) <= self.radius * 1.001:
            raise ValueError(f"the camera {self.camera} is inside the sphere of radius {self.radius}")
        if self.shape == "sphere" and np.linalg.norm(self.light) <= self.radius:
            raise ValueError(f"the light {self.light} is inside the sphere of radius {self.radius}")
        if self.shape == "patch" and self.camera[2] <= 0:
            raise ValueError("the camera must be above the patch (camera z > 0)")
        return self

    @classmethod
    def sphere(cls, **overrides) -> "Scene":
        """The thesis's section of a sphere at 1920 x 1080 (overrides as keywords)."""
        return cls(**{"shape": "sphere", **overrides})

    @classmethod
    def patch(cls, **overrides) -> "Scene":
        """A flat patch seen at about 40° above its plane, lit from the left."""
        return cls(**{**PATCH_DEFAULTS, **overrides})


PATCH_DEFAULTS = {"shape": "patch", "camera": (0.0, -3.0, 2.6), "up": (0.0, 0.0, 1.0), "fov_deg": 40.0,
                  "light": (-1.5, -1.0, 3.0), "radius": 1.5}


def load_scene(path: str | Path) -> Scene:
    """A scene from a YAML file (keys as in `Scene`; `shape` picks the defaults); ConfigError names file, key, line."""
    p = Path(path)
    raw = read_bytes(p, "scene file")
    data = parse_yaml(raw, p, "scene file")
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the scene file must be a mapping of keys, got {type(data).__name__}")
    defaults = PATCH_DEFAULTS if data.get("shape") == "patch" else {}
    try:
        return Scene.model_validate({**defaults, **data})
    except ValidationError as exc:
        raise ConfigError(validation_message(p, exc, yaml_key_lines(raw))) from None
