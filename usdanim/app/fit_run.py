"""``usdanim fit`` as functions: picture -> cut-out -> template -> fit -> texture -> files.

:func:`fit_picture` runs the whole fit for a picture file: the cut-out, its
contour loop and the inpainted plate (:func:`usdanim.app.cutout.prepare_picture`),
the template (a file, or the built-in one, built once per process), the 2D
joints (:mod:`usdanim.app.inputs`), the body's fit from ``place`` to
``thickness`` (:func:`usdanim.fit.body.pipeline.fit_template`), then
:func:`finish_fit`: ``texture`` (:func:`usdanim.fit.body.texture.build_texture`),
``bind`` (:mod:`usdanim.fit.bind`, the options chosen by
:func:`usdanim.app.binding.binding_options`), the rig, and ``quality``. With
``shape="flat"`` (``--shape flat``) the steps after the cut-out are
:func:`fit_flat_picture`'s instead: ``place``, the sheet and its weights
(:mod:`usdanim.fit.flat`), the picture as texture, the rig and ``quality``.
:func:`refit` re-runs from ``outline`` on a fitted stage: its stored contour, its
camera, the template as the fit started from (``usdanim:fit:templatePoints``)
and its - possibly edited - correspondences (``usdanim:fit:anchors:*``).
:func:`write_fitted` writes the stage and the files beside it.

Pixel coordinates of user files (joints, correspondences) are the picture
file's pixels (x right, y down, origin at the top-left corner, pixel centres
at +0.5); they are scaled to the working picture when the picture was
reduced (``max_side``). Everything stored in the stage is in working pixels.

The joints and correspondences files are read by :mod:`usdanim.app.inputs`.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from usdanim.app.binding import binding_options
from usdanim.app.inputs import read_correspondences, read_template_joints
from usdanim.errors import InputError
from usdanim.fit.bind import WEIGHTS, BindingOptions, FitBinding, bind
from usdanim.fit.body.options import FitOptions
from usdanim.fit.body.pipeline import BodyFit, correspondences_of, fit_template, run_fit
from usdanim.fit.character import FitPicture, FittedCharacter
from usdanim.fit.joints.auto import automatic_joints
from usdanim.fit.joints.place import placed_as
from usdanim.fit.prepared import PreparedTemplate
from usdanim.fit.rig import make_rig
from usdanim.image.contour import ContourLoop, contour_loop, loop_length
from usdanim.template.model import Template

__all__ = [
    "builtin",
    "load_fit_template",
    "fit_contour",
    "fit_picture",
    "fit_flat_picture",
    "finish_fit",
    "judge",
    "refit",
    "write_fitted",
]

log = logging.getLogger(__name__)

#: Vertices of the built-in template ``usdanim fit`` uses without ``--template``.
BUILTIN_VERTICES = 10_000


def builtin(vertices: int = BUILTIN_VERTICES) -> Template:
    """The built-in template (:func:`usdanim.app.template.builtin_template`: the shipped
    data at 10k vertices; other counts are built once per process, in a child process
    that a signal stops, which takes 10-50 s); the same object on every call."""
    from usdanim.app.template import builtin_template

    return builtin_template(vertices)


def load_fit_template(path: str | os.PathLike[str] | None) -> tuple[Template, str | None]:
    """The template to fit and its file (absolute) - the built-in one for None."""
    if path is None:
        return builtin(), None
    from usdanim.app.template import load_template

    return load_template(path), str(Path(path).resolve())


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


def fit_picture(
    image: str | os.PathLike[str],
    *,
    template: str | os.PathLike[str] | Template | PreparedTemplate | None = None,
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
    shape: str = "inflated",
) -> FittedCharacter:
    """Fit a template to the character in ``image`` (the whole ``usdanim fit``, no writing).

    Parameters
    ----------
    image
        The picture file.
    template
        A template file, a :class:`Template`, a
        :class:`~usdanim.fit.prepared.PreparedTemplate` (its template-only work kept
        by a caller fitting many pictures), or None for the built-in one.
    mask, rect, kind
        The cut-out (see :func:`usdanim.app.cutout.prepare_picture`).
    joints
        Optional 2D joints file (our JSON, char_cfg.yaml, COCO keypoints).
        Without it (and with ``auto_joints``) they are found from the cut-out's
        shape (:func:`usdanim.fit.joints.auto.automatic_joints`; ``usdanim fit`` says so).
    person
        A COCO file's person by annotation id (else the one under ``rect``).
    correspondences
        Optional correspondences JSON (module notes) replacing the automatic ones.
    texture
        Build the texture (the step ``texture``); without it the character keeps its colour.
    template_source
        The file a template given as an object was loaded from (the
        stage records it, as for a ``template`` file); ignored otherwise.
    weights
        ``"template"`` (the paper: the template's weights) or ``"fitted"``
        (bone heat on the fitted mesh and skeleton, :mod:`usdanim.fit.bind`); the rest
        of the binding is chosen from the template's content
        (:func:`usdanim.app.binding.binding_options`).
    quality
        Measure the fit's quality and apply the gate (``refusal``,
        :mod:`usdanim.fit.quality`).
    shape
        ``"inflated"`` (the paper's body, :mod:`usdanim.fit.body`) or ``"flat"`` (the
        cut-out on a sheet in the picture plane, :mod:`usdanim.fit.flat`; ``weights``,
        ``options``, ``correspondences`` and ``texture`` are the body's and ignored).
    """
    from usdanim.app.cutout import prepare_picture
    from usdanim.fit.flat.pipeline import SHAPES

    if shape not in SHAPES:
        raise InputError(f"shape must be one of {', '.join(SHAPES)}, got {shape!r}")

    clock = _Clock()
    prep = None
    if isinstance(template, PreparedTemplate):
        prep, template = template, template.template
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
    prep = prep or PreparedTemplate(tpl)
    prepared = prepare_picture(image, mask=mask, rect=rect, kind=kind)
    clock.lap("cut-out, contour and inpainting")
    pic = prepared.picture
    size = pic.size
    loop = fit_contour(prepared.cutout.outline_source)
    joints2d = None
    if joints is not None:
        joints2d = read_template_joints(
            joints, tpl, Path(image).name, pic.scale, size, pic.original_size,
            person=person, rect=rect,
        )  # fmt: skip
    elif auto_joints:
        joints2d = automatic_joints(prepared.cutout.mask, tpl, loop.points, size,
                                    source=str(image))  # fmt: skip
    given = names = None
    if correspondences is not None:
        given, names = read_correspondences(correspondences, scale=pic.scale)
    clock.lap("contour loop and inputs")
    cut = prepared.cutout
    picture = FitPicture(
        rgb=np.asarray(pic.rgb),
        mask=np.asarray(cut.mask, dtype=bool),
        plate=np.asarray(prepared.plate),
        loops=(loop,) + tuple(lp for lp in prepared.loops if lp.part != loop.part),
        source=str(Path(image).resolve()),
        original_size=pic.original_size,
        working_scale=float(pic.scale),
        kind=cut.kind,
        method=cut.method,
        rect=cut.rect,
    )
    if shape == "flat":
        return fit_flat_picture(tpl, picture, joints2d, quality=quality, clock=clock,
                                template_source=tpl_source,
                                contour_source=str(image if mask is None else mask))  # fmt: skip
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
        body=prep.body(),
    )
    clock.lap("fit (place to thickness)")
    return finish_fit(result, tpl, picture, texture=texture,
                      binding=FitBinding(chosen, builtin_template=is_builtin),
                      heat=prep.heat(chosen), quality=quality, template_source=tpl_source,
                      clock=clock)  # fmt: skip


def fit_flat_picture(
    template: Template,
    picture: FitPicture,
    joints2d,
    *,
    quality: bool = True,
    template_source: str | None = None,
    contour_source: str | None = None,
    clock: _Clock | None = None,
) -> FittedCharacter:
    """The flat character (``usdanim fit --shape flat``): ``place`` (the camera, the
    template posed to ``joints2d``), the sheet, its weights and texture (the picture,
    :mod:`usdanim.fit.flat.pipeline`), the rig and ``quality``
    (:func:`usdanim.fit.flat.pipeline.flat_quality`)."""
    from usdanim.fit.flat.pipeline import fit_flat, flat_texture
    from usdanim.fit.joints.place import place

    clock = clock or _Clock()
    loop = picture.loops[0]
    placement = place(template, loop.points, (picture.rgb.shape[1], picture.rgb.shape[0]),
                      joints2d=joints2d, contour_source=contour_source)  # fmt: skip
    clock.lap("place")
    fit = fit_flat(placement, [lp.points for lp in picture.loops])
    clock.lap("sheet and weights")
    atlas = flat_texture(fit, picture.rgb, picture.mask)
    rig = make_rig(fit.posed, fit.points, fit.bind_world, faces=fit.mesh.faces,
                   weights=(fit.joint_indices, fit.joint_weights))  # fmt: skip
    character = FittedCharacter(
        rig, fit, picture, texture=atlas, weights_source="fitted",
        binding=None, template_source=template_source,
    )  # fmt: skip
    if quality:
        character = judge(character)
        clock.lap("quality")
    return replace(character, timings=tuple(clock.rows))


def finish_fit(
    fit: BodyFit,
    template: Template,
    picture: FitPicture,
    *,
    binding: FitBinding,
    texture: bool = True,
    heat: tuple[np.ndarray, np.ndarray] | None = None,
    quality: bool = True,
    template_source: str | None = None,
    clock: _Clock | None = None,
) -> FittedCharacter:
    """The steps after the body's fit: ``texture`` (4.5, when asked), ``bind``
    (:func:`usdanim.fit.bind.bind` with ``binding.options``) and ``quality`` (the
    figures and the gate, :func:`judge`), and the character they make.

    ``template`` is the unposed template the fit started from, ``picture`` the
    picture side, ``heat`` the template's :func:`usdanim.fit.bind.pelvis_heat` when the
    caller has it (a caller fitting many pictures to one template).
    """
    from usdanim.fit.body.texture import body_texture

    clock = clock or _Clock()
    atlas = None
    if texture:
        atlas = body_texture(fit.posed, fit.points, fit.camera, picture.rgb, picture.mask)
        clock.lap("texture")
    options = binding.options
    b = bind(template, fit.posed, fit.points, fit.bind_world, fit.joints, options, heat=heat)
    bound = None
    if b.joint_indices is not None and b.joint_weights is not None:
        bound = (b.joint_indices, b.joint_weights)
    clock.lap("bind")
    rig = make_rig(fit.posed, fit.points, fit.bind_world, weights=bound,
                   blend_drivers=b.blend_drivers, blend_fractions=b.blend_fractions)  # fmt: skip
    character = FittedCharacter(rig, fit, picture, texture=atlas, weights_source=options.weights,
                                binding=binding, template_source=template_source)  # fmt: skip
    if quality:
        character = judge(character)
        clock.lap("quality")
    return replace(character, timings=tuple(clock.rows))


def judge(character: FittedCharacter) -> FittedCharacter:
    """``character`` with its measured quality and the gate's verdict (``refusal``, None
    when it passes; :mod:`usdanim.fit.quality`), against the joints its fit was given."""
    from usdanim.fit.flat.pipeline import FlatFit, flat_quality
    from usdanim.fit.quality import assess

    fit = character.fit
    if isinstance(fit, FlatFit):
        q, refusal = flat_quality(character.rig, fit, character.picture.mask,
                                  fit.given_joints or None)  # fmt: skip
        return replace(character, quality=q, refusal=refusal)
    q, refusal = assess(character.rig, fit.posed.points, character.camera, character.picture.mask,
                        fit.given_joints or None)  # fmt: skip
    return replace(character, quality=q, refusal=refusal)


def refit(
    stage_path: str | os.PathLike[str],
    *,
    correspondences: str | os.PathLike[str] | None = None,
    options: FitOptions | None = None,
    texture: bool = True,
    quality: bool = True,
) -> FittedCharacter:
    """Re-run the fit from ``outline`` on a fitted stage (``usdanim fit --from``).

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
    placement = placed_as(stored.template, loop.points, cam, given=stored.given_joints,
                          contour_source=where)  # fmt: skip
    user = correspondences_of(given, names, c_path, labels=labels, source=source)
    result = run_fit(placement, options=options, correspondences=user,
                     mask=np.asarray(mask, dtype=bool)).result()  # fmt: skip
    clock.lap("fit (outline to thickness)")
    picture = FitPicture(
        rgb=np.asarray(pic.rgb),
        mask=mask,
        plate=np.asarray(plate.rgb),
        loops=rec.loops,
        source=source_path,
        original_size=original_size,
        working_scale=rec.working_scale,
        kind=rec.kind,
        method=rec.method,
        rect=rec.rect,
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
    return finish_fit(result, start, picture, texture=texture,
                      binding=FitBinding(recorded, builtin_template=is_builtin),
                      quality=quality, template_source=stored.template_path,
                      clock=clock)  # fmt: skip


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
) -> dict[str, Path]:
    """Write the fitted stage and its files; returns what was written, by role.

    Beside ``output`` (``<stem>`` its name without suffix): ``<stem>_texture.png``
    (the atlas, when there is one), ``<stem>_plate.png``, ``<stem>_mask.png``
    (assets the stage references by relative path), the overlays
    ``<stem>_fit.png`` (paper Figure 2) and ``<stem>_skeleton.png`` (Figure 4),
    and with ``usdz`` a packaged ``<stem>.usdz`` too. For a ``.usdz`` output
    the assets are only inside the package. ``inputs`` are never overwritten.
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
    protected = [*inputs, character.picture.source]
    if character.template_source:
        protected.append(character.template_source)
    for path in files.values():
        check_not_input(path, protected)
    images = {"plate": character.picture.plate, "mask": character.picture.mask}
    if character.texture is not None:
        images["texture"] = character.texture.image
    images["overlay"] = fit_overlay(character)
    images["skeleton"] = skeleton_overlay(character)
    assets: dict[str, str] = {k: files[k].name for k in ("texture", "plate", "mask") if k in files}
    with transaction():  # all the files, or (on any error) none of them
        for key, image in images.items():
            write_image(files[key], image)
        for key in ("stage", "usdz") if "usdz" in files else ("stage",):
            write_fit_stage(character, files[key], assets=assets)
        if suffix == ".usdz":  # packaged: the loose assets are not needed beside it
            for key in assets:
                discard(files.pop(key))
    return files
