"""`usdanim demo` end to end: every output exists, opens with its own reader and validates."""

import cv2
import OpenImageIO as oiio  # noqa: N813 (the conventional name)
import pytest
from pxr import Usd, UsdSkel

from usdanim.app.demo import DEMO_FILES
from usdanim.usd.validate import errors_only, validate_file

pytestmark = pytest.mark.slow  # whole commands end to end (pyproject markers)


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The demo's folder and what it printed (one line per stage)."""
    import contextlib
    import io

    from usdanim.cli import main

    out = tmp_path_factory.mktemp("demo") / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["demo", "-o", str(out)]) == 0
    return out, printed.getvalue()


@pytest.fixture(scope="module")
def demo_dir(demo_run):
    return demo_run[0]


def test_the_template_step_says_where_the_template_came_from(demo_run):
    """The package data holds the built-in template (usdanim.template.shipped): the demo
    loads it, and its first line says so rather than naming a build step it did not run."""
    from usdanim.template import shipped

    assert shipped.data_is_current()
    steps = demo_run[1].splitlines()[1:]  # after the "usdanim demo -> FOLDER" header
    assert steps[0].startswith("template (built-in, shipped data) "), demo_run[1]


def test_every_output_exists(demo_dir):
    for name in DEMO_FILES.values():
        assert (demo_dir / name).is_file(), name
    for side in ("fit", "skeleton", "texture", "plate", "mask"):
        assert (demo_dir / f"character_{side}.png").is_file(), side
    leftovers = [p.name for p in demo_dir.iterdir() if p.name.startswith(".")]
    assert leftovers == []


@pytest.mark.parametrize("role", ["template", "character", "animated", "usdz"])
def test_stages_open_and_validate(demo_dir, role):
    path = demo_dir / DEMO_FILES[role]
    stage = Usd.Stage.Open(str(path))
    assert stage.GetDefaultPrim().GetPath().pathString == "/Character"
    assert any(p.IsA(UsdSkel.Skeleton) for p in stage.Traverse())
    assert errors_only(validate_file(path)) == []


def test_animated_stage_plays_the_walk(demo_dir):
    """One SkelAnimation with a sample on every frame the BVH declares."""
    stage = Usd.Stage.Open(str(demo_dir / DEMO_FILES["animated"]))
    anims = [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)]
    assert len(anims) == 1
    samples = UsdSkel.Animation(anims[0]).GetRotationsAttr().GetTimeSamples()
    text = (demo_dir / DEMO_FILES["motion"]).read_text()
    declared = int(text.split("Frames:")[1].split()[0])
    assert len(samples) == declared == 108


def _image_spec(path):
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    n = 0
    while inp.seek_subimage(n, 0):
        n += 1
    inp.close()
    return spec, n


def test_images_open_with_openimageio(demo_dir):
    pic, _ = _image_spec(demo_dir / DEMO_FILES["picture"])
    for name in ("sheet", "picture_mask"):
        spec, _ = _image_spec(demo_dir / DEMO_FILES[name])
        assert spec.width > 0 and spec.height > 0
    fit, _ = _image_spec(demo_dir / "character_fit.png")  # paper Figure 2, on the picture
    assert (fit.width, fit.height) == (pic.width, pic.height)
    skel, _ = _image_spec(demo_dir / "character_skeleton.png")  # Figure 4: before | after
    assert (skel.width, skel.height) == (2 * pic.width, pic.height)


def test_movies_have_every_frame(demo_dir):
    stage = Usd.Stage.Open(str(demo_dir / DEMO_FILES["animated"]))
    frames = int(stage.GetEndTimeCode() - stage.GetStartTimeCode()) + 1
    cap = cv2.VideoCapture(str(demo_dir / DEMO_FILES["mp4"]))
    assert cap.isOpened()
    count = 0
    while cap.read()[0]:
        count += 1
    cap.release()
    assert count == frames
    _, gif_frames = _image_spec(demo_dir / DEMO_FILES["gif"])
    assert gif_frames == frames


def test_rendered_fitted_sample_matches_the_pictures_true_mask(demo_dir):
    """The fitted character, drawn by the raster through the stage's picture camera,
    covers the sample's exact mask (drawn by the sample generator) with IoU >= 0.97."""
    import numpy as np

    from usdanim.image.io import read_mask
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    stage = open_stage(demo_dir / DEMO_FILES["character"])
    session = RenderSession(stage, [0.0], plate=False, samples=1)
    alpha = session.render(0.0)[..., 3] > 0.5
    truth = read_mask(demo_dir / DEMO_FILES["picture_mask"], alpha.shape[::-1])
    iou = np.logical_and(alpha, truth).sum() / np.logical_or(alpha, truth).sum()
    print(f"\ndemo: rendered fitted character vs the sample's exact mask: IoU {iou:.4f}")
    assert iou >= 0.97
