"""The reversible name sanitiser."""

import pytest
from pxr import Sdf

from usdanim.names import sanitize_name, sanitize_names, unsanitize_name

CASES = [
    "Hips",
    "mixamorig:Hips",
    "Left Arm",
    "1stJoint",
    "joint_Root",
    "a_xb",
    "__x",
    "_x41_",
    "Hips/End Site",
    "Ünïcødé",
    "a.b-c",
]


@pytest.mark.parametrize("name", CASES)
def test_sanitized_is_identifier_and_reversible(name):
    token = sanitize_name(name)
    assert Sdf.Path.IsValidIdentifier(token), token
    assert unsanitize_name(token) == name


def test_valid_identifiers_unchanged():
    for name in ("Hips", "LeftUpLeg", "joint_Root", "_private"):
        assert sanitize_name(name) == name


def test_duplicates_get_suffixes():
    assert sanitize_names(["a", "b", "a", "a"]) == ["a", "b", "a__2", "a__3"]
    # a later duplicate skips a suffix an earlier name already has: siblings stay unique
    assert sanitize_names(["a", "a__2", "a"]) == ["a", "a__2", "a__3"]


def test_empty_name_rejected():
    with pytest.raises(ValueError):
        sanitize_name("")


def test_anchor_names_stay_unique_beside_a_joint_named_like_a_repeat():
    """usdanim.app.fit_run.anchor_names: a name per anchor from its vertex's main joint,
    ``_2``, ``_3`` ... on repeats, never a name that is already taken (here a joint that is
    itself called ``Hand_2``)."""
    from types import SimpleNamespace

    import numpy as np

    from usdanim.fit.body.pipeline import anchor_names

    skeleton = SimpleNamespace(names=("Hand", "Hand_2", "Head"))
    posed = SimpleNamespace(skeleton=skeleton, joint_indices=np.array([[0], [1], [0], [2], [0]]))
    got = anchor_names(posed, np.arange(5))
    assert got == ("Hand", "Hand_2", "Hand_3", "Head", "Hand_4")
    assert len(set(got)) == len(got)
