"""``usdanim fit`` as functions: picture -> cut-out -> template -> fit -> texture -> files.

:func:`fit_picture` runs the whole fit for a picture file: the cut-out, its
contour loop and the inpainted plate (:func:`usdanim.app.cutout.prepare_picture`),
the template (a file, or the built-in one, built once per process), the 2D
joints (:mod:`usdanim.fit.joints.joints2d`), steps 1-7
(:func:`usdanim.fit.body.pipeline.fit_template`)
and the texture (step 8, :func:`usdanim.fit.body.texture.build_texture`).
:func:`refit` re-runs steps 3-8 from a fitted stage: its stored contour, its
camera, the template as the fit started from (``usdanim:fit:templatePoints``)
and its - possibly edited - correspondences (``usdanim:fit:anchors:*``).
:func:`write_fitted` writes the stage and the files beside it.

Pixel coordinates of user files (joints, correspondences) are the picture
file's pixels (x right, y down, origin at the top-left corner, pixel centres
at +0.5); they are scaled to the working picture when the picture was
reduced (``max_side``). Everything stored in the stage is in working pixels.

Correspondences JSON (``--correspondences``)::

    {"correspondences": [{"name": "headTop", "vertex": 1234, "point": [x, y]}, ...]}

``vertex`` is a template vertex on the silhouette loop (the stage's
``usdanim:fit:silhouette:indices`` lists them), ``point`` where it goes on the
character's outline; ``name`` is optional. They must run round both loops in
the same order.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from usdanim.app.binding import FitBinding, binding_options
from usdanim.errors import InputError
from usdanim.fit.bind import WEIGHTS, BindingOptions, bind
from usdanim.fit.body.pipeline import FitOptions, FitResult, fit_template
from usdanim.fit.character import FittedCharacter, bind_local, fitted_rest_transforms
from usdanim.image.contour import ContourLoop, contour_loop, loop_length
from usdanim.names import unique_name
from usdanim.template.model import Template

__all__ = [
    "FittedCharacter",
    "builtin",
    "load_fit_template",
    "read_correspondences",
    "fitted_rest_transforms",
    "bind_local",
    "anchor_names",
    "fit_contour",
    "character_texture",
    "fit_picture",
    "finish_fit",
    "judge",
    "refit",
    "write_fitted",
]

log = logging.getLogger(__name__)

#: Vertices of the built-in template ``usdanim fit`` uses without ``--template``.
BUILTIN_VERTICES = 10_000


@functools.lru_cache(maxsize=2)
def builtin(vertices: int = BUILTIN_VERTICES) -> Template:
    """The built-in template (the shipped data at 10k vertices; other counts are built
    once per process, which takes 10-50 s)."""
    from usdanim.template.shipped import builtin_template

    return builtin_template(vertices)


def load_fit_template(path: str | os.PathLike[str] | None) -> tuple[Template, str | None]:
    """The template to fit and its file (absolute) - the built-in one for None."""
    if path is None:
        return builtin(), None
    from usdanim.app.template import load_template

    return load_template(path), str(Path(path).resolve())


def read_correspondences(
    path: str | os.PathLike[str], *, scale: float = 1.0
) -> tuple[list[tuple[int, tuple[float, float]]], list[str]]:
    """Read a correspondences JSON (see the module notes).

    Returns ``[(vertex, (x, y) working pixels)]`` and a name per entry.
    Raises :class:`InputError` naming the file and the entry.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read the correspondences ({exc.strerror})", path=p) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", path=p, line=exc.lineno) from None
    items = data.get("correspondences") if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise InputError(
            'expected {"correspondences": [{"vertex": N, "point": [x, y]}, ...]}', path=p
        )
    out, names = [], []
    for k, item in enumerate(items):
        label = f"correspondences[{k}]"
        if not isinstance(item, dict) or "vertex" not in item or "point" not in item:
            raise InputError('each entry needs "vertex" and "point"', path=p, element=label)
        name = str(item.get("name") or label)
        v = item["vertex"]
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"vertex must be a whole number, got {v!r}", path=p, element=name)
        try:
            x, y = (float(c) for c in item["point"])
        except (TypeError, ValueError):
            raise InputError("point must be [x, y]", path=p, element=name) from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise InputError("point must be finite", path=p, element=name)
        out.append((int(v), (x * scale, y * scale)))
        names.append(name)
    if len(set(names)) != len(names):
        raise InputError("correspondence names must be unique", path=p)
    return out, names


def anchor_names(result: FitResult) -> tuple[str, ...]:
    """A name per anchor: the joint its vertex is skinned to most (``_2``... on repeats)."""
    t = result.posed
    verts = result.silhouette[result.anchors]
    joints = t.joint_indices[verts, 0]
    taken: set[str] = set()
    return tuple(unique_name(t.skeleton.names[int(j)], taken) for j in joints)


def fit_contour(mask: np.ndarray, part: str = "body") -> ContourLoop:
    """The contour loop the fit uses: the outline of ``mask`` (bool, or a soft matte
    in [0, 1]: :func:`usdanim.image.contour.contour_loop`) at about 1-pixel spacing."""
    rough = contour_loop(mask, part=part)
    count = max(64, int(round(loop_length(rough.points))))
    return contour_loop(mask, count=count, part=part)


class _Clock:
    def __init__(self) -> None:
        self.rows: list[tuple[str, float]] = []
        self._t = time.perf_counter()

    def lap(self, step: str) -> None:
        now = time.perf_counter()
        self.rows.append((step, now - self._t))
        log.debug("%s: %.2f s", step, now - self._t)
        self._t = now


def character_texture(result: FitResult, picture: np.ndarray, mask: np.ndarray):
    """Step 8 for a fit: :func:`usdanim.fit.body.texture.build_texture` with the head panel."""
    from usdanim.fit.body.texture import build_texture, head_vertex_mask

    t = result.posed
    try:
        head = head_vertex_mask(t.skeleton, t.joint_indices, t.joint_weights)
    except ValueError:  # no head joint: the back of the head is mirrored like the rest
        head = None
    # body parts (a face hidden behind another part in the picture is filled from its own):
    # each vertex's dominant skin joint
    rows = np.arange(len(t.joint_indices))
    parts = np.asarray(t.joint_indices)[rows, np.argmax(np.asarray(t.joint_weights), axis=1)]
    return build_texture(
        result.points, t.faces, picture, mask, camera=result.camera, head=head, parts=parts
    )


def _checked_joints(
    joints_path,
    template: Template,
    picture_name: str,
    scale: float,
    size: tuple[int, int],
    original: tuple[int, int],
    person: int | None = None,
    rect: tuple[int, int, int, int] | None = None,
) -> dict[str, tuple[float, float]]:
    from usdanim.fit.joints.joints2d import joints_to_template, read_joints

    kind, raw = read_joints(joints_path, picture=picture_name, size=original, person=person,
                            rect=rect)  # fmt: skip
    joints = joints_to_template(kind, raw, template.skeleton, path=joints_path)
    if len(joints) < 2:
        raise InputError(
            f"only {len(joints)} of the file's joints map to the template's joints; "
            "at least two are needed",
            path=joints_path,
        )
    out = {}
    for name, (x, y) in joints.items():
        wx, wy = float(x) * scale, float(y) * scale
        if not (0 <= wx <= size[0] and 0 <= wy <= size[1]):
            raise InputError(
                f"joint at ({float(x):g}, {float(y):g}) is outside the picture "
                f"({size[0] / scale:.0f}x{size[1] / scale:.0f} pixels)",
                path=joints_path,
                element=name,
            )
        out[name] = (wx, wy)
    return out


#: Joints found from the shape re-pose the template only when they lie farther than this
#: (mean, fraction of the outline's height) from the template's own joints placed by the
#: outline's bounds: its own projection deviates 2.1 %, the nearest generated pose that
#: differs (the sample figure in a T-pose, tests/test_shape_joints.py) 4.2 %.
POSE_TOLERANCE = 0.03


def _pose_deviation(template: Template, contour: np.ndarray, size, joints2d: dict) -> float:
    """Mean distance of ``joints2d`` (pixels) from the template's joints placed by the
    contour's bounds (step 1 without joints), over the contour's height."""
    from usdanim.camera import PictureCamera

    pts = np.asarray(template.points, dtype=np.float64)
    joints = template.joint_positions()
    root = int(np.flatnonzero(template.skeleton.parents < 0)[0])
    cam = PictureCamera.fit_to_pixels(int(size[0]), int(size[1]), np.asarray(contour),
                                      pts[:, :2], plane_z=float(joints[root, 2]))  # fmt: skip
    px = cam.world_to_pixel(joints)
    names = list(template.skeleton.names)
    d = [np.linalg.norm(px[names.index(n)] - np.asarray(xy)) for n, xy in joints2d.items()]
    return float(np.mean(d)) / max(float(np.ptp(np.asarray(contour)[:, 1])), 1.0)


def shape_joints_for(mask: np.ndarray, template: Template, *, source: str = "") -> dict:
    """``{template joint: (x, y) mask pixels}`` found from the cut-out's shape
    (:func:`usdanim.fit.joints.shape_joints.shape_joints`, the template's bone ratios);
    {} (the fit then places by the bounds) when the shape has no head and feet."""
    from usdanim.fit.joints.shape_joints import (
        NEEDED_ROLES,
        ratios_from_template,
        roles_to_names,
        shape_joints,
    )
    from usdanim.motion.joint_map import joint_roles

    missing = sorted(set(NEEDED_ROLES) - set(joint_roles(template.skeleton).values()))
    if missing:  # not a humanoid template: nothing to match a figure's joints to
        log.info("%s: the template has no %s joint; placing by the outline's bounds",
                 source, ", ".join(missing))  # fmt: skip
        return {}
    try:
        found = shape_joints(mask, ratios_from_template(template))
    except ValueError as exc:
        say = log.info if "too small" in str(exc) else log.warning  # tiny: the fit says so
        say("%s: no --joints, and none found from the cut-out's shape (%s); "
            "placing by the outline's bounds", source, exc)  # fmt: skip
        return {}
    names = roles_to_names(found.joints, template.skeleton)
    low = sorted(k for k, c in found.confidence.items() if c < 0.5)
    log.info(
        "%s: no --joints given; %d 2D joints found from the cut-out's shape%s "
        "(see them with `usdanim joints`, correct and pass them back with --joints)",
        source, len(names), f", guessed: {', '.join(low)}" if low else "",
    )  # fmt: skip
    return names


def fit_picture(
    image: str | os.PathLike[str],
    *,
    template: str | os.PathLike[str] | Template | None = None,
    mask: str | os.PathLike[str] | None = None,
    rect: tuple[int, int, int, int] | None = None,
    kind: str = "auto",
    joints: str | os.PathLike[str] | None = None,
    correspondences: str | os.PathLike[str] | None = None,
    options: FitOptions | None = None,
    texture: bool = True,
    template_source: str | os.PathLike[str] | None = None,
    weights: str = "template",
    quality: bool = True,
    auto_joints: bool = True,
    person: int | None = None,
) -> tuple[FittedCharacter, FitBinding]:
    """Fit a template to the character in ``image`` (the whole ``usdanim fit``, no writing):
    the fitted character and what its stage records of its binding (:func:`write_fitted`).

    Parameters
    ----------
    image
        The picture file.
    template
        A template file, a :class:`Template`, or None for the built-in one.
    mask, rect, kind
        The cut-out (see :func:`usdanim.app.cutout.prepare_picture`).
    joints
        Optional 2D joints file (our JSON, char_cfg.yaml, COCO keypoints).
        Without it (and with ``auto_joints``) they are found from the cut-out's
        shape (:func:`shape_joints_for`; ``usdanim fit`` says so).
    person
        A COCO file's person by annotation id (else the one under ``rect``).
    correspondences
        Optional correspondences JSON (module notes) replacing the automatic ones.
    texture
        Build the texture (step 8); without it the character keeps its colour.
    template_source
        The file a :class:`Template` given as ``template`` was loaded from (the
        stage records it, as for a ``template`` file); ignored otherwise.
    weights
        ``"template"`` (the paper: the template's weights) or ``"fitted"``
        (bone heat on the fitted mesh and skeleton, :mod:`usdanim.fit.bind`); the rest
        of the binding is chosen from the template's content
        (:func:`usdanim.app.binding.binding_options`).
    quality
        Measure the fit's quality and apply the gate (``refusal``,
        :mod:`usdanim.fit.quality`).
    """
    from usdanim.app.cutout import prepare_picture

    clock = _Clock()
    if isinstance(template, Template):
        tpl = template
        tpl_source = None if template_source is None else str(Path(template_source).resolve())
        # the built-in template's identity is the object builtin() returns, not its content
        is_builtin = tpl_source is None and tpl.source == "builtin" and tpl is builtin()
    else:
        tpl, tpl_source = load_fit_template(template)
        is_builtin = tpl_source is None
        clock.lap("template")
    if weights not in WEIGHTS:
        raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")
    chosen = binding_options(tpl, weights)
    prepared = prepare_picture(image, mask=mask, rect=rect, kind=kind)
    clock.lap("cut-out, contour and inpainting")
    pic = prepared.picture
    size = pic.size
    loop = fit_contour(prepared.cutout.outline_source)
    joints2d = None
    if joints is not None:
        joints2d = _checked_joints(
            joints, tpl, Path(image).name, pic.scale, size, pic.original_size,
            person=person, rect=rect,
        )  # fmt: skip
    elif auto_joints:
        joints2d = shape_joints_for(prepared.cutout.mask, tpl, source=str(image))
        if joints2d and _pose_deviation(tpl, loop.points, size, joints2d) < POSE_TOLERANCE:
            log.info("%s: the joints found match the template's own pose; not re-posed", image)
            joints2d = None
    given = names = None
    if correspondences is not None:
        given, names = read_correspondences(correspondences, scale=pic.scale)
    clock.lap("contour loop and inputs")
    result = fit_template(
        tpl,
        loop.points,
        size,
        joints2d=joints2d,
        correspondences=given,
        correspondence_names=names,
        correspondence_path=None if correspondences is None else str(correspondences),
        options=options,
        mask=np.asarray(prepared.cutout.mask, dtype=bool),
        contour_source=str(image if mask is None else mask),
    )
    clock.lap("fit (steps 1-7)")
    atlas = character_texture(result, pic.rgb, prepared.cutout.mask) if texture else None
    if texture:
        clock.lap("texture (step 8)")
    loops = (loop,) + tuple(lp for lp in prepared.loops if lp.part != loop.part)
    cut = prepared.cutout
    character = FittedCharacter(
        result=result,
        template_rest=np.array(tpl.skeleton.rest_local),
        material=tpl.materials[0],
        loops=loops,
        picture=np.asarray(pic.rgb),
        mask=np.asarray(cut.mask, dtype=bool),
        plate=np.asarray(prepared.plate),
        source=str(Path(image).resolve()),
        original_size=pic.original_size,
        working_scale=float(pic.scale),
        kind=cut.kind,
        method=cut.method,
        rect=cut.rect,
        texture=atlas,
        anchor_names=tuple(names) if names is not None else anchor_names(result),
        anchor_source="user" if given is not None else "auto",
        template_source=tpl_source,
        timings=tuple(clock.rows),
        given_joints=joints2d,
    )
    character = finish_fit(character, tpl, joints2d, binding=chosen, quality=quality,
                           clock=clock)  # fmt: skip
    return character, FitBinding(chosen, builtin_template=is_builtin)


def finish_fit(character: FittedCharacter, template: Template, joints2d=None, *,
               binding: BindingOptions, heat: tuple[np.ndarray, np.ndarray] | None = None,
               quality: bool = True, clock: _Clock | None = None) -> FittedCharacter:  # fmt: skip
    """The binding (:func:`usdanim.fit.bind.bind` with ``binding``) and the quality gate
    for a fitted character.

    ``template`` is the unposed template the fit started from, ``joints2d`` the
    given 2D joints (working pixels) or None, ``heat`` the template's
    :func:`usdanim.fit.bind.pelvis_heat` when the caller has it.
    """
    from dataclasses import replace

    r = character.result
    b = bind(template, character.template, r.points, r.bind_world, r.joints, binding, heat=heat)
    weights = None
    if b.joint_indices is not None and b.joint_weights is not None:
        weights = (b.joint_indices, b.joint_weights)
    character = replace(
        character,
        weights=weights,
        weights_source=binding.weights,
        blend_drivers=b.blend_drivers,
        blend_fractions=b.blend_fractions,
    )
    if binding.weights == "fitted" and clock is not None:
        clock.lap("weights on the fitted shape")
    if quality:
        character = judge(character, joints2d)
        if clock is not None:
            clock.lap("quality")
    if clock is not None:
        character = replace(character, timings=tuple(clock.rows))
    return character


def judge(character: FittedCharacter, joints2d=None) -> FittedCharacter:
    """``character`` with its measured quality and the gate's verdict (``refusal``, None
    when it passes; :mod:`usdanim.fit.quality`). ``joints2d``: the given 2D joints
    (working pixels) or None."""
    from dataclasses import replace

    from usdanim.fit.quality import count_legs, gate, measure_quality

    q = measure_quality(character, character.mask, joints2d)
    return replace(character, quality=q, refusal=gate(q, n_legs=count_legs(character.mask)))


def refit(
    stage_path: str | os.PathLike[str],
    *,
    correspondences: str | os.PathLike[str] | None = None,
    options: FitOptions | None = None,
    texture: bool = True,
    quality: bool = True,
) -> tuple[FittedCharacter, FitBinding]:
    """Re-run steps 3-8 from a fitted stage (``usdanim fit --from``); the refitted
    character and what its stage records of its binding (:func:`write_fitted`).

    Reuses the stage's contour loop, camera, the template as the fit started
    from and its correspondences (``usdanim:fit:anchors:vertices`` and
    ``:points``, edited or not; a ``correspondences`` file replaces them).
    The picture, mask and plate are read from the files the record names.
    ``quality`` measures the refitted character and applies the gate (``refusal``)
    as :func:`fit_picture` does. It is bound as the record says (``usdanim:fit:binding:*``)
    against the template the record names (:func:`_start_template`).
    """
    from usdanim.image.io import read_mask, read_picture
    from usdanim.usd.fit_stage import read_fit_record

    clock = _Clock()
    stored = read_fit_record(stage_path)
    where = str(stage_path)
    rec = stored.picture
    cam = rec.camera
    size = (cam.width, cam.height)

    def found(what: str, value: str | None, authored: str | None) -> str:
        """``value``, the file the record names; InputError when it is not found."""
        if value is None:
            says = f"names the {what} @{authored}@, which is not found"
            if not authored:
                says = f"names no {what}"
            raise InputError(
                f"the fitting record {says} (paths are relative to the stage); put it back "
                "or fit from the picture again",
                path=where,
            )
        return value

    source_path = found("source picture", stored.source_path, rec.source)
    mask_path = found("mask", stored.mask_path, rec.mask)
    plate_path = found("plate", stored.plate_path, rec.plate)
    max_side = 0 if rec.working_scale == 1.0 else max(size)
    pic = read_picture(source_path, max_side=max_side)
    if pic.size != size:
        raise InputError(
            f"the picture is now {pic.size[0]}x{pic.size[1]} working pixels, the record "
            f"{size[0]}x{size[1]}; fit from the picture again",
            path=source_path,
        )
    mask = read_mask(mask_path, size)
    plate = read_picture(plate_path, max_side=0, what="plate")
    if plate.size != size:
        raise InputError(f"the plate is not {size[0]}x{size[1]}", path=plate_path)
    clock.lap("read the stage and its files")
    if correspondences is not None:
        given, names = read_correspondences(correspondences, scale=rec.working_scale)
        c_path, labels, source = str(correspondences), names, "user"
    else:
        given = [
            (int(v), (float(x), float(y)))
            for v, (x, y) in zip(stored.anchor_vertices, stored.anchor_points, strict=True)
        ]
        names = list(stored.anchor_names)
        labels = [f"anchor {n} (usdanim:fit:anchors entry {k})" for k, n in enumerate(names)]
        c_path, source = where, stored.anchor_source
    loop = rec.loops[0]
    original_size = rec.original_size
    assert original_size is not None  # PictureRecord.__post_init__ fills it in
    result = fit_template(
        stored.template,
        loop.points,
        size,
        correspondences=given,
        correspondence_names=labels,
        correspondence_path=c_path,
        options=options,
        camera=cam,
        obey=stored.given_joints or None,
        mask=np.asarray(mask, dtype=bool),
        contour_source=where,
    )
    clock.lap("fit (steps 3-7)")
    atlas = character_texture(result, pic.rgb, mask) if texture else None
    if texture:
        clock.lap("texture (step 8)")
    character = FittedCharacter(
        result=result,
        template_rest=stored.template_rest,
        material=stored.material,
        loops=rec.loops,
        picture=np.asarray(pic.rgb),
        mask=mask,
        plate=np.asarray(plate.rgb),
        source=source_path,
        original_size=original_size,
        working_scale=rec.working_scale,
        kind=rec.kind,
        method=rec.method,
        rect=rec.rect,
        texture=atlas,
        anchor_names=tuple(names),
        anchor_source=source,
        template_source=stored.template_path,
        timings=tuple(clock.rows),
        given_joints=stored.given_joints or None,
    )
    start, is_builtin = _start_template(stored, where)
    recorded = stored.binding
    if recorded is None:
        # A stage written before usdanim:fit:binding:* was recorded: the rule of then, the
        # output binding and blend joints for the built-in template only.
        recorded = BindingOptions(weights=stored.weights_source)
        if not is_builtin:
            recorded = BindingOptions(weights=stored.weights_source, output=False,
                                     blend_drivers=())  # fmt: skip
    character = finish_fit(character, start, stored.given_joints or None, binding=recorded,
                           quality=quality, clock=clock)  # fmt: skip
    return character, FitBinding(recorded, builtin_template=is_builtin)


def _start_template(stored, where: str) -> tuple[Template, bool]:
    """The unposed template a stored fit started from, for its binding (:func:`finish_fit`),
    and whether it is the built-in one: the template file the record names (while it still
    has the record's topology), else the built-in one when the record says the fit
    started from it, else the record's own template (placed and posed)."""
    if stored.template_path is not None:
        try:
            tpl, _ = load_fit_template(stored.template_path)
        except InputError:
            log.warning("%s: the template file could not be read; bound with the record's", where)
            return stored.template, False
        same = np.array_equal(tpl.faces, stored.template.faces)
        if same and tpl.skeleton.names == stored.template.skeleton.names:
            return tpl, False
        log.warning("%s: the template file changed since the fit; bound with the record's", where)
        return stored.template, False
    if stored.builtin_template:
        return builtin(), True
    if stored.binding is None:
        # Written before the built-in template's identity was recorded: it is recognised
        # by its mesh and joints, as then.
        tpl = builtin()
        names = tuple(stored.template.skeleton.names)
        if np.array_equal(tpl.faces, stored.template.faces) and tpl.skeleton.names == names:
            return tpl, True
    return stored.template, False


def write_fitted(
    character: FittedCharacter,
    output: str | os.PathLike[str],
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
    usdz: bool = False,
    binding: FitBinding | None = None,
) -> dict[str, Path]:
    """Write the fitted stage and its files; returns what was written, by role.

    Beside ``output`` (``<stem>`` its name without suffix): ``<stem>_texture.png``
    (the atlas, when there is one), ``<stem>_plate.png``, ``<stem>_mask.png``
    (assets the stage references by relative path), the overlays
    ``<stem>_fit.png`` (paper Figure 2) and ``<stem>_skeleton.png`` (Figure 4),
    and with ``usdz`` a packaged ``<stem>.usdz`` too. ``binding``: what the record says
    of the character's binding (from :func:`fit_picture` or :func:`refit`; None: nothing).
    For a ``.usdz`` output the assets are only inside the package. ``inputs`` are never overwritten.
    Everything is computed before the first file is written; the files go
    into place together, or (if any fails) none does (:mod:`usdanim.fileio`).
    """
    from usdanim.fileio import check_not_input, discard, transaction
    from usdanim.fit.overlay import fit_overlay, skeleton_overlay
    from usdanim.image.io import write_image
    from usdanim.usd.fit_stage import write_fit_stage
    from usdanim.usd.stage import check_usd_suffix

    out = Path(output)
    suffix = check_usd_suffix(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError("output folder does not exist; create it first", path=folder)
    files: dict[str, Path] = {"stage": out}
    if character.texture is not None:
        files["texture"] = folder / f"{out.stem}_texture.png"
    files["plate"] = folder / f"{out.stem}_plate.png"
    files["mask"] = folder / f"{out.stem}_mask.png"
    files["overlay"] = folder / f"{out.stem}_fit.png"
    files["skeleton"] = folder / f"{out.stem}_skeleton.png"
    if usdz and suffix != ".usdz":
        files["usdz"] = folder / f"{out.stem}.usdz"
    protected = [*inputs, character.source]
    if character.template_source:
        protected.append(character.template_source)
    for path in files.values():
        check_not_input(path, protected)
    images = {"plate": character.plate, "mask": character.mask}
    if character.texture is not None:
        images["texture"] = character.texture.image
    images["overlay"] = fit_overlay(character)
    images["skeleton"] = skeleton_overlay(character)
    assets: dict[str, str] = {k: files[k].name for k in ("texture", "plate", "mask") if k in files}
    with transaction():  # all the files, or (on any error) none of them
        for key, image in images.items():
            write_image(files[key], image)
        options = None if binding is None else binding.options
        builtin_template = binding is not None and binding.builtin_template
        for key in ("stage", "usdz") if "usdz" in files else ("stage",):
            write_fit_stage(character, files[key], assets=assets, binding=options,
                            builtin_template=builtin_template)  # fmt: skip
        if suffix == ".usdz":  # packaged: the loose assets are not needed beside it
            for key in assets:
                discard(files.pop(key))
    return files
