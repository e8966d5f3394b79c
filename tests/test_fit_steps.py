"""The body's fit as named steps (usdanim.fit.body.pipeline): a rerun from any step with
the earlier results kept gives what a whole fresh fit gives, down to the written stage.

What an editor does after a drag: a moved joint reruns from ``place`` (the template's
preparation kept), a moved correspondence from ``correspond`` or ``deform`` (the skin's
factorised solve kept). The reference is a whole fit of the moved inputs from scratch,
and the comparison is the written ``.usda`` byte for byte (same inputs, same bytes).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fit_family import family_case

from usdanim.fit.body.pipeline import STEPS, correspondences_of, fit_template, rerun, run_fit
from usdanim.fit.joints.place import place


@pytest.fixture(scope="module")
def drawn(builtin_small):
    """A family figure (exact mask and joints) and its fit, run step by step."""
    from usdanim.app.fit_run import fit_contour
    from usdanim.fit.body.steps import prepare_body

    case = family_case(3)
    loop = fit_contour(case.mask)
    size = (case.mask.shape[1], case.mask.shape[0])
    body = prepare_body(builtin_small)
    placement = place(builtin_small, loop.points, size, joints2d=case.joints)
    run = run_fit(placement, body=body, mask=case.mask)
    return case, loop, size, run


def _stage_text(template, fit, mask, folder) -> bytes:
    """The fit written as a stage (no texture, no gate), its bytes."""
    from usdanim.app.binding import binding_options
    from usdanim.app.fit_run import finish_fit
    from usdanim.fit.bind import FitBinding
    from usdanim.fit.character import FitPicture
    from usdanim.image.contour import contour_loop
    from usdanim.usd.fit_stage import write_fit_stage

    blank = np.zeros(mask.shape + (3,), np.float32)
    size = (mask.shape[1], mask.shape[0])
    picture = FitPicture(rgb=blank, mask=mask, plate=blank, loops=(contour_loop(mask),),
                         source=str(folder / "picture.png"), original_size=size)  # fmt: skip
    character = finish_fit(fit, template, picture, texture=False, quality=False,
                           binding=FitBinding(binding_options(template)))  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    path = write_fit_stage(character, folder / "fit.usda",
                           assets={"plate": "plate.png", "mask": "mask.png"})  # fmt: skip
    return path.read_bytes()


def _same_fit(a, b) -> None:
    """Two BodyFits equal array for array."""
    for name in ("points", "joints", "bind_world", "silhouette", "anchors", "anchor_pixels",
                 "targets_pixels"):  # fmt: skip
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.thickness.ratio, b.thickness.ratio)
    assert a.anchor_names == b.anchor_names and a.anchor_source == b.anchor_source


@pytest.mark.parametrize("step", STEPS)
def test_a_rerun_with_nothing_changed_is_the_run_itself(drawn, step):
    """From every step, unchanged inputs give the run's own results bit for bit."""
    run = drawn[3]
    again = rerun(run, step, placement=run.placement if step == "place" else None)
    _same_fit(again.result(), run.result())


def test_a_moved_joint_reruns_from_place_as_a_whole_fit(drawn, builtin_small, tmp_path):
    """A wrist dragged 12 px: rerun from ``place`` (the template's preparation kept) ==
    a whole fresh fit with the moved joint, written stage byte for byte; and it moved."""
    case, loop, size, run = drawn
    moved = dict(case.joints)
    x, y = moved["LeftHand"]
    moved["LeftHand"] = (x + 12.0, y - 12.0)
    again = rerun(run, "place", placement=place(builtin_small, loop.points, size, joints2d=moved))
    assert again.body is run.body
    whole = fit_template(builtin_small, loop.points, size, joints2d=moved, mask=case.mask)
    _same_fit(again.result(), whole)
    assert not np.array_equal(again.result().joints, run.result().joints)
    ours = _stage_text(builtin_small, again.result(), case.mask, tmp_path / "rerun")
    theirs = _stage_text(builtin_small, whole, case.mask, tmp_path / "whole")
    assert ours == theirs
    assert ours != _stage_text(builtin_small, run.result(), case.mask, tmp_path / "before")


def test_a_moved_correspondence_reruns_from_correspond_and_deform(drawn, builtin_small, tmp_path):
    """The fit's own anchors given back as a user's, one slid along the contour: rerun
    from ``correspond`` and from ``deform`` (the skin factorisation of the first run
    reused, not rebuilt) == a whole fresh fit with those correspondences."""
    case, loop, size, run = drawn
    r = run.result()
    pixels = zip(r.silhouette[r.anchors], r.anchor_pixels, strict=True)
    entries = [(int(v), (float(x), float(y))) for v, (x, y) in pixels]
    # one slid along the contour (a correspondence stays on the outline): 10 contour points
    k = len(entries) // 3
    contour = np.asarray(loop.points, dtype=np.float64)
    near = int(np.argmin(np.linalg.norm(contour - entries[k][1], axis=1)))
    x, y = contour[(near + 10) % len(contour)]
    entries[k] = (entries[k][0], (float(x), float(y)))
    names = [f"c{i}" for i in range(len(entries))]
    user = correspondences_of(entries, names, "moved.json")
    from_correspond = rerun(run, "correspond", correspondences=user)
    assert from_correspond.deformation.skin is run.deformation.skin  # the solve reused
    from_deform = rerun(run, "deform", correspondences=user,
                        correspondence=from_correspond.correspondence)  # fmt: skip
    assert from_deform.deformation.skin is run.deformation.skin
    whole = fit_template(builtin_small, loop.points, size, joints2d=case.joints,
                         correspondences=entries, correspondence_names=names,
                         correspondence_path="moved.json", mask=case.mask)  # fmt: skip
    _same_fit(from_correspond.result(), whole)
    _same_fit(from_deform.result(), whole)
    assert not np.array_equal(whole.points, r.points)
    theirs = _stage_text(builtin_small, whole, case.mask, tmp_path / "whole")
    assert _stage_text(builtin_small, from_deform.result(), case.mask, tmp_path / "d") == theirs


def test_a_rerun_refuses_what_its_step_does_not_take(drawn):
    run = drawn[3]
    with pytest.raises(ValueError, match="needs the new placement"):
        rerun(run, "place")
    with pytest.raises(ValueError, match="not of 'deform'"):
        rerun(run, "deform", placement=run.placement)
    with pytest.raises(ValueError, match="step must be one of"):
        rerun(run, "texture")


def test_a_prepared_template_is_made_once_and_changes_nothing(drawn, builtin_small):
    """PreparedTemplate keeps the body's preparation and the pelvis heat: asked twice it
    gives the same objects, and a fit with it equals one without it."""
    from usdanim.app.binding import binding_options
    from usdanim.fit.bind import pelvis_heat
    from usdanim.fit.prepared import PreparedTemplate

    case, loop, size, run = drawn
    prep = PreparedTemplate(builtin_small)
    assert prep.body() is prep.body()
    options = binding_options(builtin_small)
    heat = prep.heat(options)
    assert heat is prep.heat(options)
    want = pelvis_heat(builtin_small, options.heat, options.influences)
    assert all(np.array_equal(a, b) for a, b in zip(heat, want, strict=True))
    assert prep.heat(dataclasses.replace(options, weights="fitted")) is None
    with_prep = fit_template(builtin_small, loop.points, size, joints2d=case.joints,
                             mask=case.mask, body=prep.body())  # fmt: skip
    _same_fit(with_prep, run.result())


def test_a_rerun_from_deform_reuses_the_gaps_systems_while_they_hold(drawn):
    """The gaps between parts get extra skin handles (close_gaps); with the same targets
    the rerun from ``deform`` finds the same handles and reuses their factorised system
    and the mask's distance field instead of making them again; a rerun from ``outline``
    (a new outline) makes them anew."""
    run = drawn[3]
    assert run.deformation.gap_fits  # this figure has gaps (its arms against its body)
    again = rerun(run, "deform", correspondence=run.correspondence)
    assert again.deformation.gaps is run.deformation.gaps
    assert all(a is b for a, b in zip(again.deformation.gap_fits, run.deformation.gap_fits,
                                      strict=True))  # fmt: skip
    assert np.array_equal(again.deformation.xy, run.deformation.xy)
    fresh = rerun(run, "outline")
    assert fresh.deformation.gaps is not run.deformation.gaps
    assert not any(a is b for a in fresh.deformation.gap_fits for b in run.deformation.gap_fits)
    assert np.array_equal(fresh.deformation.xy, run.deformation.xy)
