"""Two-frame magnification against the truth: :func:`looming.relative_scale` on rendered pairs."""

from __future__ import annotations

from typing import Any, Sequence

from ..core.geometry import plane_from_slant_tilt
from ..robust.scale import relative_scale
from ..synthetic.render import render_plane
from ..synthetic.scenes import DEFAULT_CAMERA
from ..synthetic.textures import load_texture

__all__ = ["SCALES", "scale_rows", "worst_scale_error"]

#: The magnifications of the Oxford-style check: 1.02 to 2.
SCALES = (1.02, 1.05, 1.1, 1.25, 1.5, 2.0)


def scale_rows(textures: Sequence[str], scales: Sequence[float] = SCALES, r0_mm: float = 800.0) -> list[dict[str, Any]]:
    """``relative_scale`` of fronto-parallel pairs rendered at ``(r0, r0 / m)``, both directions.

    One row per texture and magnification: ``est`` (a -> b, true ``m``),
    ``err = |est / m - 1|``, and the same for the inverse pair (true ``1/m``);
    None where the estimate is invalid.
    """
    cam = DEFAULT_CAMERA
    roi = (20, 20, cam.width - 20, cam.height - 20)  # room for a window enlarged by 2
    rows = []
    for tex_name in textures:
        tex = load_texture(tex_name)
        a = render_plane(cam, tex, plane_from_slant_tilt(r0_mm), roi=roi)
        for m in scales:
            b = render_plane(cam, tex, plane_from_slant_tilt(r0_mm / m), roi=roi)
            fwd, back = relative_scale(a, b, cam), relative_scale(b, a, cam)
            rows.append(
                {
                    "texture": tex_name, "true": m,
                    "est": fwd.scale if fwd.valid else None, "err": abs(fwd.scale / m - 1) if fwd.valid else None,
                    "est_inverse": back.scale if back.valid else None,
                    "err_inverse": abs(back.scale * m - 1) if back.valid else None,
                }
            )
    return rows


def worst_scale_error(rows: Sequence[dict[str, Any]]) -> float | None:
    """The largest error over both directions of every row (None if any is invalid)."""
    errs = [e for r in rows for e in (r["err"], r["err_inverse"])]
    return None if any(e is None for e in errs) or not errs else max(errs)
