"""The BTF renderer: a BTF on a sphere section or a flat patch (docs/render.md).

    from btfrig.render import open_btf, render, Scene
    frame = render(open_btf("DATASET"), Scene.sphere())
    frame.radiance, frame.mask, frame.srgb(), frame.luminance()

Modules: `btf` (reading BTFs), `scene` (the scene model), `geometry` (per-pixel surface,
frames, directions, texels), `interpolate` (direction interpolation, `resample`),
`texture` (mip atlases and lookups), `renderer` (`render`, `Rendering`), `reference`
(the plain NumPy renderer the fast one is checked against).
"""

from .btf import BTF, from_arrays, open_btf
from .errors import RenderError
from .interpolate import resample
from .renderer import Rendering, render
from .scene import Scene, load_scene

__all__ = ["BTF", "RenderError", "Rendering", "Scene", "from_arrays", "load_scene", "open_btf", "render", "resample"]
