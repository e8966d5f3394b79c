"""Which joint of a motion drives which joint of a character, with no configuration.

Every joint of both skeletons gets a *role* (``hips``, ``spine.0`` …,
``chest``, ``neck.0`` …, ``head``, and per side ``clavicle``, ``upper_arm``,
``forearm``, ``hand``, ``hip_joint``, ``thigh``, ``shin``, ``foot``, ``toe``),
then joints with the same role are paired (docs/DESIGN.md, "Retargeting").

Names are read through :func:`split_name`: namespace and rig prefixes go
(``mixamorig:``, ``joint_``, ``Bip01``, ``DEF-`` …), the side comes from
``Left``/``Right`` prefixes, ``L_``/``l_``/``L.`` prefixes, a capital ``L``
before a capital letter (``LHipJoint``, CMU) and ``_L``/``.L``/``_l``/``Left``
suffixes; separators and case are dropped.

Roles follow from the hierarchy, not from one name. Only the hands (``hand``,
``wrist``) and feet (``foot``, ``ankle``) are found by name; their ancestors
are then forearm, upper arm, clavicle (and shin, thigh, hip joint), skipping
twist/roll helpers. So old CMU and Perfume files, where ``LeftShoulder`` is the
upper arm (its child is ``LeftElbow``), and Mixamo / CMU-MotionBuilder files,
where ``LeftShoulder`` is the clavicle and ``LeftArm`` the upper arm, both come
out right. The spine is the path from the hips to the head: the joints up to
the one the arms hang from (the chest) are ``spine.*``, the rest ``neck.*``.
Spines and necks of different lengths are matched end to end and spread in
between. Finger joints pair only when side and normalised name agree.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from usdanim.errors import InputError
from usdanim.skeleton import Skeleton

__all__ = ["JointMap", "split_name", "joint_roles", "map_joints", "read_joint_map_json"]

_PREFIX = re.compile(
    r"^(?:.*[:|])?"  # namespaces: mixamorig:Hips, Armature|Hips
    r"(?:(?:mixamorig\d*|bip0*1|cc_base|def|org|jnt|joint|bone)(?:[_\-. ]+|(?=(?-i:[A-Z]))))?",
    re.IGNORECASE,
)
_SIDE_PREFIX = (
    re.compile(r"^(left|right)", re.IGNORECASE),
    re.compile(r"^([LRlr])[_\-. ]+"),
    re.compile(r"^([LR])(?=[A-Z])"),
)
_SIDE_SUFFIX = (
    re.compile(r"[_\-. ]+(left|right|[LRlr])$", re.IGNORECASE),
    re.compile(r"(?<=[a-z])(Left|Right|L|R)$"),
)
_SEPARATORS = re.compile(r"[_\-. ]+")

_HIPS = {"hips", "hip", "pelvis"}
_HEAD = {"head"}
_HAND = {"hand", "wrist"}
_FOOT = {"foot", "ankle"}
_TOE = re.compile(r"^(toebase|toes?|ball)\d*$")
_SPINE = re.compile(r"^(spine|chest|upperchest|lowerback|back|torso|abdomen|waist|belly)\d*$")
_NECK = re.compile(r"^neck\d*$")
_HELPER = re.compile(r"(twist|roll|end$|site$|nub$|top$|tip$)")
_FINGER = re.compile(r"(thumb|index|middle|ring|pinky|pinkie|little|finger)")
_ARM_PART = ("forearm", "upper_arm", "clavicle")
_LEG_PART = ("shin", "thigh", "hip_joint")


def split_name(name: str) -> tuple[str | None, str]:
    """``(side, base)``: side ``"L"``, ``"R"`` or None; base lower-case without separators.

    >>> split_name("mixamorig:LeftForeArm"), split_name("UpperArm_L"), split_name("LHipJoint")
    (('L', 'forearm'), ('L', 'upperarm'), ('L', 'hipjoint'))
    """
    rest = _PREFIX.sub("", name, count=1) or name
    side = None
    for pattern in _SIDE_PREFIX:
        m = pattern.match(rest)
        if m and len(rest) > m.end():
            side = m.group(0).strip("_-. ")[0].upper()
            rest = rest[m.end() :]
            break
    if side is None:
        for pattern in _SIDE_SUFFIX:
            m = pattern.search(rest)
            if m and m.start() > 0:
                side = m.group(1)[0].upper()
                rest = rest[: m.start()]
                break
    return side, _SEPARATORS.sub("", rest).lower()


def joint_roles(skeleton: Skeleton) -> dict[str, str]:
    """Role of each joint that has one (see the module notes); joint name → role.

    Blend joints (:mod:`usdanim.motion.blend`) have none: no motion drives them.
    """
    if skeleton.blends:
        from usdanim.motion.blend import core_skeleton

        return joint_roles(core_skeleton(skeleton))
    names, parents = skeleton.names, [int(p) for p in skeleton.parents]
    parts = [split_name(n) for n in names]
    helper = [bool(_HELPER.search(b)) for _, b in parts]
    roles: dict[int, str] = {}

    # The hips by name; else (after the legs) the joint the legs hang from.
    hips = next((j for j, (s, b) in enumerate(parts) if s is None and b in _HIPS), -1)

    def walk_up(anchor: int, labels: tuple[str, ...], side: str) -> int:
        """Label the anchor's ancestors; return the topmost labelled joint."""
        top, j, k = anchor, parents[anchor], 0
        while j >= 0 and j != hips and k < len(labels):
            s, b = parts[j]
            if helper[j]:
                j = parents[j]
                continue
            if s is None and not (labels[k] == "clavicle" and b in ("collar", "clavicle")):
                break
            if s is not None and s != side:
                break
            roles[j] = f"{labels[k]}.{side}"
            top, j, k = j, parents[j], k + 1
        return top

    arm_tops, leg_tops = [], []
    for side in ("L", "R"):
        hand = _first(parts, helper, side, lambda b: b in _HAND)
        if hand is not None:
            roles[hand] = f"hand.{side}"
            arm_tops.append(walk_up(hand, _ARM_PART, side))
        foot = _first(parts, helper, side, lambda b: b in _FOOT)
        if foot is not None:
            roles[foot] = f"foot.{side}"
            leg_tops.append(walk_up(foot, _LEG_PART, side))
            toe = next(
                (
                    c
                    for c in skeleton.children(foot)
                    if not helper[c] and (_TOE.match(parts[c][1]) or parts[c][1] in _FOOT)
                ),
                None,
            )
            if toe is not None:
                roles[toe] = f"toe.{side}"
    for j, (s, b) in enumerate(parts):
        if s is not None and j not in roles and _FINGER.search(b) and not helper[j]:
            roles[j] = f"finger.{s}.{_finger_key(b)}"

    if hips < 0 and leg_tops and parents[leg_tops[0]] >= 0:
        hips = parents[leg_tops[0]]
    if hips >= 0:
        roles[hips] = "hips"
    head = next((j for j, (s, b) in enumerate(parts) if s is None and b in _HEAD), None)
    if head is not None:
        roles[head] = "head"
        path = []
        j = parents[head]
        while j >= 0 and j != hips:
            path.append(j)
            j = parents[j]
        path.reverse()
        if j == hips >= 0:
            chest = {parents[t] for t in arm_tops if parents[t] in path}
            cut = max((path.index(c) for c in chest), default=None)
            if cut is not None and _NECK.match(parts[path[cut]][1]):
                cut -= 1  # arms hung from the neck (3ds Max Biped): the neck is not spine
            if cut is None:
                cut = max((i for i, p in enumerate(path) if _SPINE.match(parts[p][1])), default=-1)
            path = [p for p in path if not helper[p]]
            spine = [p for p in path if path.index(p) <= cut] if cut >= 0 else []
            neck = [p for p in path if p not in spine]
            for i, p in enumerate(spine):
                roles[p] = f"spine.{i}"
            for i, p in enumerate(neck):
                roles[p] = f"neck.{i}"
    return {names[j]: r for j, r in sorted(roles.items())}


def _first(parts, helper, side, test) -> int | None:
    return next(
        (j for j, (s, b) in enumerate(parts) if s == side and not helper[j] and test(b)), None
    )


def _finger_key(base: str) -> str:
    """Finger names compared without hand qualifiers: 'handindex1', 'inhandindex' → 'index…'."""
    return re.sub(r"^(?:in)?(?:hand|finger)(?=thumb|index|middle|ring|pink|little)", "", base)


@dataclass(frozen=True)
class JointMap:
    """Target joint → source joint pairs, with the roles that produced them.

    Attributes
    ----------
    pairs : tuple of (target, source)
        In target joint order.
    target_roles, source_roles : dict
        Joint name → role, as :func:`joint_roles` found them.
    target_names, source_names : tuple of str
    overridden : tuple of str
        Target joints whose pair came from an explicit map.
    followers : tuple of str
        Target joints that follow other joints instead of a source joint (blend joints,
        :mod:`usdanim.motion.blend`): never mapped, and not reported as unmapped.
    """

    pairs: tuple[tuple[str, str], ...]
    target_roles: dict[str, str]
    source_roles: dict[str, str]
    target_names: tuple[str, ...]
    source_names: tuple[str, ...]
    overridden: tuple[str, ...] = ()
    followers: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, str]:
        return dict(self.pairs)

    @property
    def unmapped_targets(self) -> tuple[str, ...]:
        mapped = self.as_dict()
        follow = set(self.followers)
        return tuple(n for n in self.target_names if n not in mapped and n not in follow)

    @property
    def unused_sources(self) -> tuple[str, ...]:
        used = set(self.as_dict().values())
        return tuple(n for n in self.source_names if n not in used)

    def to_json(self) -> str:
        """Every target joint → its source joint or null, as JSON: edit it, pass it back."""
        mapped = self.as_dict()
        return json.dumps({t: mapped.get(t) for t in self.target_names}, indent=2) + "\n"

    def report(self) -> str:
        """A printable table of the mapping and of what stays unmapped."""
        width = max((len(t) for t in self.target_names), default=6)
        lines = [f"{'target joint':{width}s}  {'role':14s}  source joint"]
        for target, source in self.pairs:
            role = self.target_roles.get(target, "")
            mark = "  (from map)" if target in self.overridden else ""
            lines.append(f"{target:{width}s}  {role:14s}  {source}{mark}")
        own = len(self.target_names) - len(self.followers)
        lines.append(f"{len(self.pairs)} of {own} target joints mapped")
        if self.followers:
            lines.append(f"{len(self.followers)} blend joints follow their drivers")
        if self.unmapped_targets:
            lines.append(
                "unmapped target joints (keep their rest pose): " + ", ".join(self.unmapped_targets)
            )
        if self.unused_sources:
            lines.append("unused source joints: " + ", ".join(self.unused_sources))
        return "\n".join(lines)


def _spread(targets: list[str], sources: list[str], single: int) -> list[tuple[str, str]]:
    """Pair two chains end to end, the inner joints spread evenly (no joint used twice)."""
    n, m = len(targets), len(sources)
    if not n or not m:
        return []
    if n == 1:
        return [(targets[0], sources[single])]
    if m == 1:
        return [(targets[single], sources[0])]
    if n <= m:
        return [(t, sources[round(i * (m - 1) / (n - 1))]) for i, t in enumerate(targets)]
    return [(targets[round(k * (n - 1) / (m - 1))], s) for k, s in enumerate(sources)]


def _chain(roles: dict[str, str], kind: str) -> list[str]:
    items = [(int(r.split(".")[1]), n) for n, r in roles.items() if r.startswith(kind + ".")]
    return [n for _, n in sorted(items)]


def map_joints(
    source: Skeleton,
    target: Skeleton,
    *,
    overrides: Mapping[str, str | None] | None = None,
    source_label: str | os.PathLike[str] | None = None,
    overrides_label: str | os.PathLike[str] | None = None,
) -> JointMap:
    """Map ``source`` (the motion's) joints onto ``target`` (the character's) joints.

    Parameters
    ----------
    overrides
        Target joint → source joint (or None to leave it unmapped), applied over
        the automatic pairs; see :func:`read_joint_map_json`.
    source_label
        Names the motion (e.g. its file) in errors.
    overrides_label
        Names the file ``overrides`` came from (the ``--map`` JSON) in errors.

    Raises
    ------
    InputError
        If no joint maps (with a hint to pass a JSON map), or an override
        names a joint that does not exist.
    """
    t_roles, s_roles = joint_roles(target), joint_roles(source)
    by_role = {r: n for n, r in s_roles.items()}
    pairs: dict[str, str] = {}
    for name, role in t_roles.items():
        if not role.startswith(("spine.", "neck.")) and role in by_role:
            pairs[name] = by_role[role]
    for kind, single in (("spine", -1), ("neck", 0)):
        pairs.update(_spread(_chain(t_roles, kind), _chain(s_roles, kind), single))
    overridden = []
    for t, s in (overrides or {}).items():
        named: str | None
        for named, names, what in ((t, target.names, "target"), (s, source.names, "source")):
            if named is not None and named not in names:
                raise InputError(
                    f"the joint map names {named!r}, which is not a {what} joint; "
                    f"{what} joints: {', '.join(names)}",
                    path=overrides_label,
                    element=named,
                )
        if s is None:
            pairs.pop(t, None)
        else:
            pairs[t] = s
        overridden.append(t)
    if not pairs:
        raise InputError(
            "no joint of the motion maps to the character (source joints: "
            f"{', '.join(source.names[:12])}{' …' if source.n_joints > 12 else ''}); "
            'give a JSON joint map {"target joint": "source joint"}',
            path=source_label,
        )
    ordered = tuple((n, pairs[n]) for n in target.names if n in pairs)
    followers = tuple(target.names[b.joint] for b in target.blends)
    return JointMap(ordered, t_roles, s_roles, target.names, source.names, tuple(overridden),
                    followers)  # fmt: skip


def read_joint_map_json(path: str | os.PathLike[str]) -> dict[str, str | None]:
    """Read a joint map ``{"target joint": "source joint" | null, ...}`` from JSON."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("joint map not found", path=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the joint map: {exc}", path=p) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", path=p, line=exc.lineno) from None
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and (v is None or isinstance(v, str)) for k, v in data.items()
    ):
        raise InputError(
            'a joint map must be a JSON object {"target joint": "source joint" or null}', path=p
        )
    return data
