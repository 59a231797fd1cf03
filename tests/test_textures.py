import numpy as np
import pytest
from conftest import brodatz_or_skip

from looming import LoomingError
from looming.synthetic.textures import brodatz_names, load_texture, make_blobs


@pytest.mark.parametrize("name", ["brick", "grass", "gravel", "blobs", "dots"])
def test_embedded_textures_load(name):
    t = load_texture(name)
    assert t.image.dtype == np.float32 and t.image.ndim == 2
    assert 0.0 <= t.image.min() and t.image.max() <= 1.0
    # the 200 px window at 1000 mm (f = 800) is 250 mm of fronto-parallel surface: inside one sheet
    assert min(t.size_mm) >= 250.0


def test_blobs_are_separate_discs_of_one_size():
    img, centres = make_blobs(size_px=256, rng=5)
    dx = np.abs(centres[:, None, 0] - centres[None, :, 0]); dx = np.minimum(dx, 256 - dx)
    dy = np.abs(centres[:, None, 1] - centres[None, :, 1]); dy = np.minimum(dy, 256 - dy)
    dist = np.hypot(dx, dy) + np.eye(len(centres)) * 1e9
    assert dist.min() >= 4.8 * 5.0 - 1e-9
    # black area = N discs of radius 5 px
    assert (1 - img).sum() == pytest.approx(len(centres) * np.pi * 25, rel=0.02)


def test_texture_errors(tmp_path):
    with pytest.raises(LoomingError, match="unknown texture"):
        load_texture("no_such_texture")
    with pytest.raises(LoomingError, match="not found"):
        load_texture(str(tmp_path / "missing.png"))
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(LoomingError, match="cannot read"):
        load_texture(str(bad))


def test_image_file_texture(tmp_path):
    import cv2

    p = tmp_path / "t.png"
    cv2.imwrite(str(p), (np.random.default_rng(0).uniform(0, 255, (64, 80))).astype(np.uint8))
    t = load_texture(str(p))
    assert t.image.shape == (64, 80) and t.size_mm[0] == pytest.approx(512.0)


def test_brodatz_plates_load():
    brodatz_or_skip()
    names = brodatz_names()
    assert {"D66", "D101"} <= set(names)
    for n in names:
        t = load_texture(n)
        assert min(t.size_mm) >= 400.0


@pytest.mark.parametrize("name", ["brick", "grass", "gravel"])
def test_photos_are_scikit_images_own_pixels(name):
    from importlib.util import find_spec
    from pathlib import Path

    import skimage.data

    from looming.synthetic.textures import _skimage_photo

    # the file is there (else the fallback, skimage's own fetcher, would be compared with itself)
    assert any((Path(r) / "data" / f"{name}.png").is_file() for r in find_spec("skimage").submodule_search_locations)
    np.testing.assert_array_equal(_skimage_photo(name), getattr(skimage.data, name)())
