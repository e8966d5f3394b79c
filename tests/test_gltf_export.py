"""``usdanim export``: glTF 2.0 that the Khronos validator passes and three.js poses right.

The files are exported from stages made here (the built-in template, the fitted sample
character, that character animated, the template animated with a ``motion`` variant
set). Checked against clients that are not ours:

- the Khronos ``gltf-validator`` (npm, run through node): no error, no warning;
- ``pygltflib`` reading the file back: the joints, the inverse bind matrices (OpenUSD's
  bindTransforms inverted), four influences per vertex summing to 1, the animation's
  span in seconds;
- three.js's ``GLTFLoader`` in headless Chromium (driven by playwright): the vertices
  it skins at several times equal OpenUSD's skinning (``UsdSkel.SkinningQuery``) of
  the same points within 1e-4 of the character's height.

Without node / the npm packages / chromium / playwright those tests skip with the
reason, except under CI=true, where ``.ci/run`` installs them and they must run.
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdSkel
from scipy.spatial import cKDTree
from usd_skinned import skinned_points

from usdanim import names

REPO = Path(__file__).resolve().parents[1]
JS = REPO / "tests" / "js"
CHROMIUM = "/usr/bin/chromium"
CI = os.environ.get("CI") == "true"
BODY = f"{names.CHARACTER_PATH}/{names.BODY_NAME}"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _need(ok: bool, why: str) -> None:
    if not ok:
        if CI:
            pytest.fail(f"CI must run this test: {why}")
        pytest.skip(why)


@pytest.fixture(scope="module")
def exported(builtin_stage, fitted_stage, flat_stage, shared_data, tmp_path_factory):
    """{label: (stage, glb)} exported by the CLI."""
    from usdanim.cli import main

    out = tmp_path_factory.mktemp("gltf")
    walk = REPO / "samples" / "walk.bvh"
    animated = out / "walk.usdc"
    assert main(["animate", str(fitted_stage), "--bvh", str(walk), "--end", "30",
                 "-o", str(animated), "-q"]) == 0  # fmt: skip
    flat_animated = out / "flat_walk.usdc"
    assert main(["animate", str(flat_stage), "--bvh", str(walk), "--end", "30",
                 "-o", str(flat_animated), "-q"]) == 0  # fmt: skip
    variants = out / "variants.usdc"
    cmu = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    assert main(["animate", str(builtin_stage), "--bvh", str(walk), "--bvh", str(cmu),
                 "--start", "10", "--end", "20", "--variants", "-o", str(variants),
                 "-q"]) == 0  # fmt: skip
    made = {}
    for label, stage, suffix in (
        ("template", builtin_stage, ".glb"),
        ("fitted", fitted_stage, ".glb"),
        ("fitted_gltf", fitted_stage, ".gltf"),
        ("animated", animated, ".glb"),
        ("variants", variants, ".glb"),
        ("flat", flat_stage, ".glb"),
        ("flat_animated", flat_animated, ".glb"),
    ):
        target = out / f"{label}{suffix}"
        assert main(["export", str(stage), "-o", str(target), "-q"]) == 0, label
        made[label] = (Path(stage), target)
    return made


def _gltf(path: Path):
    from pygltflib import GLTF2

    doc = GLTF2().load(str(path))
    blob = doc.binary_blob() if path.suffix == ".glb" else None
    if blob is None:
        import base64

        blob = base64.b64decode(doc.buffers[0].uri.split(",", 1)[1])

    def read(index: int) -> np.ndarray:
        acc = doc.accessors[index]
        view = doc.bufferViews[acc.bufferView]
        dtype = {5126: np.float32, 5123: np.uint16, 5125: np.uint32}[acc.componentType]
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
        start = view.byteOffset + (acc.byteOffset or 0)
        return np.frombuffer(blob, dtype, acc.count * width, start).reshape(acc.count, width)

    return doc, read


@pytest.mark.parametrize(
    "label", ["template", "fitted", "fitted_gltf", "animated", "variants", "flat", "flat_animated"]
)
def test_khronos_validator_finds_no_error_or_warning(exported, label):
    _need(shutil.which("node") is not None, "node is not installed")
    _need((JS / "node_modules" / "gltf-validator").is_dir(), "run 'npm ci' in tests/js")
    _, target = exported[label]
    run = subprocess.run(
        ["node", str(JS / "validate.mjs"), str(target)], capture_output=True, text=True, check=True
    )
    issues = json.loads(run.stdout)["issues"]
    shown = [f"{m['code']}: {m['message']}" for m in issues["messages"] if m["severity"] <= 1]
    print(f"{label}: {issues['numErrors']} errors, {issues['numWarnings']} warnings, "
          f"{issues['numInfos']} infos")  # fmt: skip
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, shown


@pytest.mark.parametrize(
    "label", ["fitted", "fitted_gltf", "animated", "variants", "flat", "flat_animated"]
)
def test_skin_and_animation_are_openusds(exported, label):
    stage_path, target = exported[label]
    doc, read = _gltf(target)
    stage = Usd.Stage.Open(str(stage_path))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.SKELETON_NAME}"))
    bind = np.array(skel.GetBindTransformsAttr().Get(), dtype=np.float64).reshape(-1, 4, 4)
    skin = doc.skins[0]
    assert [doc.nodes[j].name for j in skin.joints] == list(
        skel.GetPrim().GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES).Get()
    )
    ibm = read(skin.inverseBindMatrices).reshape(-1, 4, 4).astype(np.float64)
    assert np.allclose(ibm @ bind, np.eye(4), atol=1e-5)
    prim = doc.meshes[0].primitives[0]
    weights = read(prim.attributes.WEIGHTS_0)
    joints = read(prim.attributes.JOINTS_0)
    assert weights.shape[1] == 4 and np.allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    assert joints.max() < len(skin.joints)
    if label.startswith("fitted") or label == "flat":  # no motion
        assert not doc.animations
        return
    vset = stage.GetPrimAtPath(names.CHARACTER_PATH).GetVariantSets().GetVariantSet("motion")
    variants = vset.GetVariantNames() if vset else []
    assert [a.name for a in doc.animations] == (variants or ["motion"])
    tcps, start = stage.GetTimeCodesPerSecond(), stage.GetStartTimeCode()
    for animation in doc.animations:
        if variants:
            vset.SetVariantSelection(animation.name)
        anim = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSource()
        times = UsdSkel.Animation(anim).GetRotationsAttr().GetTimeSamples()
        seconds = read(animation.samplers[0].input)[:, 0]
        assert np.allclose(seconds, (np.array(times) - start) / tcps, atol=1e-6)


def _serve(folder: Path):
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):  # keep the test output clean
            pass

    handler = functools.partial(Quiet, directory=str(folder))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _three(folder: Path, glb: Path, times, screenshot: Path | None = None):
    """three.js's skinned vertices of ``glb`` at ``times`` seconds: (T, N, 3), and its info."""
    _need(Path(CHROMIUM).exists(), f"{CHROMIUM} is not installed (apt-get install chromium)")
    _need((JS / "node_modules" / "three").is_dir(), "run 'npm ci' in tests/js")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need(False, "playwright is not installed (pip install -e '.[test]')")
    site = folder / "site"
    site.mkdir()
    (site / "node_modules").symlink_to(JS / "node_modules")
    shutil.copyfile(JS / "sample.html", site / "sample.html")
    shutil.copyfile(glb, site / glb.name)
    server = _serve(site)
    errors: list[str] = []
    try:
        with sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                str(folder / "profile"),  # a fresh user-data-dir
                executable_path=CHROMIUM,
                args=CHROMIUM_FLAGS,
                headless=True,
                viewport={"width": 480, "height": 640},
            )
            try:
                page = context.new_page()
                page.on("pageerror", lambda e: errors.append(str(e)))
                url = f"http://127.0.0.1:{server.server_address[1]}/sample.html?file={glb.name}"
                page.goto(url)
                page.wait_for_function("window.ready || window.failed", timeout=120_000)
                assert not page.evaluate("window.failed"), page.evaluate("window.failed")
                info = page.evaluate("window.info")
                posed = np.array(page.evaluate(f"window.sample({list(map(float, times))})"))
                if screenshot is not None:
                    page.evaluate(f"window.shoot({float(times[-1])}, 480, 640)")
                    page.locator("canvas").screenshot(path=str(screenshot))
            finally:
                context.close()
    finally:
        server.shutdown()
        server.server_close()
    assert not errors, errors
    return posed.reshape(len(times), -1, 3), info


def _with_gltf_influences(stage: Usd.Stage) -> tuple[Usd.Stage, int]:
    """``stage`` and its Body's influences per point; when they are more than glTF's
    JOINTS_0/WEIGHTS_0 hold (the built-in template's output binding has 8), an in-memory
    copy whose Body keeps its four strongest, cut and renormalised by OpenUSD's own
    UsdSkel.ResizeInfluences (the influences are stored strongest first)."""
    body = UsdSkel.BindingAPI(stage.GetPrimAtPath(BODY))
    k = body.GetJointWeightsPrimvar().GetElementSize()
    if k <= 4:
        return stage, k
    copy = Usd.Stage.Open(stage.Flatten())
    body = UsdSkel.BindingAPI(copy.GetPrimAtPath(BODY))
    idx_pv, wts_pv = body.GetJointIndicesPrimvar(), body.GetJointWeightsPrimvar()
    idx, wts = idx_pv.Get(), wts_pv.Get()
    rows = np.asarray(wts).reshape(-1, k)
    assert np.all(np.diff(rows, axis=1) <= 0), "stored strongest first"
    assert UsdSkel.ResizeInfluences(idx, k, 4) and UsdSkel.ResizeInfluences(wts, k, 4)
    idx_pv.Set(idx)
    idx_pv.SetElementSize(4)
    wts_pv.Set(wts)
    wts_pv.SetElementSize(4)
    return copy, k


@pytest.mark.parametrize("label", ["animated", "fitted", "flat_animated"])
def test_threejs_skins_the_vertices_openusd_does(exported, tmp_path, label):
    """three.js skins the exported vertices where OpenUSD skins the stage's (its four
    strongest influences per point: all of them for a template's four, glTF's JOINTS_0
    of the built-in template's eight)."""
    stage_path, glb = exported[label]
    stage = Usd.Stage.Open(str(stage_path))
    tcps, start = stage.GetTimeCodesPerSecond(), stage.GetStartTimeCode()
    codes = [start, start + 7, start + 16, start + 30] if label == "animated" else [0.0]
    # docs/export_threejs.png is this picture (USDANIM_DOCS_SHOTS=1 writes it there)
    docs = os.environ.get("USDANIM_DOCS_SHOTS") == "1"
    shot = (REPO / "docs" if docs else tmp_path) / "export_threejs.png"
    shot = shot if label == "animated" else None
    posed, info = _three(tmp_path, glb, [(c - start) / tcps for c in codes], shot)
    assert info["bones"] == list(
        stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.SKELETON_NAME}")
        .GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES)
        .Get()
    )
    four, k = _with_gltf_influences(stage)
    want = skinned_points(four, BODY, codes)  # (T, V, 3): OpenUSD's own skinning
    # which USD point each glTF vertex is: its bind position (exact in float32)
    doc, read = _gltf(glb)
    bind_positions = read(doc.meshes[0].primitives[0].attributes.POSITION).astype(np.float64)
    usd_bind = np.array(stage.GetPrimAtPath(BODY).GetAttribute("points").Get(), np.float64)
    tree = cKDTree(usd_bind)
    candidates = tree.query_ball_point(bind_positions, r=1e-6)
    assert all(candidates), "every glTF vertex is one of the USD points"
    height = float(np.ptp(want[0][:, 1]))
    worst = []
    for f in range(len(codes)):
        err = np.array(
            [min(np.linalg.norm(posed[f, i] - want[f, c]) for c in cands)
             for i, cands in enumerate(candidates)]
        )  # fmt: skip
        worst.append(err.max() / height)
    print(f"{label}: three.js vs OpenUSD skinning ({k} influences, 4 in glTF), max error per "
          f"time {np.round(worst, 8)} h")  # fmt: skip
    assert max(worst) < 1e-4
    if shot is not None:  # the frame three.js drew: the textured character, not blank
        import cv2

        image = cv2.imread(str(shot))
        background = np.all(np.abs(image.astype(int) - image[0, 0]) < 8, axis=2)
        assert 0.05 < 1 - background.mean() < 0.6


def test_errors_are_one_line(exported, run_cli, tmp_path, builtin_stage):
    from conftest import one_error

    r = run_cli("export", builtin_stage, "-o", tmp_path / "x.fbx")
    one_error(r, "export", "x.fbx", ".glb or .gltf")
    assert not (tmp_path / "x.fbx").exists()
    from usdanim.cli import main

    baked = tmp_path / "baked.usda"
    walk = REPO / "samples" / "walk.bvh"
    assert main(["animate", str(builtin_stage), "--bvh", str(walk), "--end", "3",
                 "--bake-points", "-o", str(baked), "-q"]) == 0  # fmt: skip
    r = run_cli("export", baked, "-o", tmp_path / "baked.glb")
    one_error(r, "export", "point cache")
    assert not (tmp_path / "baked.glb").exists()
