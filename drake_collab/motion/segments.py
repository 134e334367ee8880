"""Body-segment names: the canonical upper-body segments and the names recordings give them.

A tracked body (a Motive bone, a KTH pose file, a BVH joint) is one of the partner's
segments when its name says so. The canonical names are Motive's skeleton names,
also the KTH Handovers@RPL files': ``hip``, ``ab``, ``chest``, ``neck``, ``head`` and
per side (``L``/``R``) ``Shoulder`` (the clavicle), ``UArm`` (upper arm), ``FArm``
(forearm), ``Hand``. A segment's origin is its proximal joint (the ``Hand`` origin is
the wrist), which is also where a BVH joint of that name sits.

:func:`segment_key` understands the other spellings: case, ``_``, ``-`` and spaces
ignored; ``left``/``right``/``l``/``r`` as the side prefix; a namespace before ``:``
(Motive's ``763:RHand``, Mixamo's ``mixamorig:RightHand``) is the person. So the
names of the BVH exports people meet are segments too: CMU and Mixamo/Rokoko/Perception
Neuron (``RightShoulder``, ``RightArm``, ``RightForeArm``, ``RightHand``), Xsens MVN
(``RightUpperArm``), Poser and Second Life (``rCollar``, ``rShldr``, ``rForeArm``,
``rHand``), the CMU ASF names (``rclavicle``, ``rhumerus``, ``rradius``, ``rwrist``).
"""

from __future__ import annotations

__all__ = ["SEGMENTS", "segment_key"]

SEGMENTS: tuple[str, ...] = (
    "hip",
    "ab",
    "chest",
    "neck",
    "head",
    *(f"{side}{limb}" for side in "LR" for limb in ("Shoulder", "UArm", "FArm", "Hand")),
)

_CENTRAL_ALIASES = {
    "hip": "hip", "hips": "hip", "pelvis": "hip",
    "ab": "ab", "abdomen": "ab", "spine": "ab",
    "chest": "chest", "thorax": "chest",
    "neck": "neck", "lowerneck": "neck", "head": "head",
}  # fmt: skip
_LIMB_ALIASES = {
    "shoulder": "Shoulder", "clavicle": "Shoulder", "collar": "Shoulder",
    "uarm": "UArm", "upperarm": "UArm", "uparm": "UArm", "arm": "UArm", "shldr": "UArm",
    "humerus": "UArm",
    "farm": "FArm", "forearm": "FArm", "lowerarm": "FArm", "elbow": "FArm", "radius": "FArm",
    "hand": "Hand", "wrist": "Hand",
}  # fmt: skip
_SIDES = (("left", "L"), ("right", "R"), ("l", "L"), ("r", "R"))


def segment_key(name: str) -> tuple[str, str] | None:
    """(person, canonical segment) of a body name; None when the name is not a segment.

    ``"taker/RFArm"`` → ``("taker", "RFArm")``; ``"763:RHand"`` → ``("763", "RHand")``;
    ``"alice/mixamorig:RightForeArm"`` → ``("alice", "RFArm")``; ``"rShldr"`` →
    ``("", "RUArm")``; ``"baton"`` → None.
    """
    person, _, segment = str(name).rpartition("/")
    namespace, _, segment = segment.rpartition(":")
    if not person:
        person = namespace
    key = segment.lower().replace("_", "").replace(" ", "").replace("-", "")
    if key in _CENTRAL_ALIASES:
        return person, _CENTRAL_ALIASES[key]
    for prefix, side in _SIDES:
        if key.startswith(prefix) and key[len(prefix) :] in _LIMB_ALIASES:
            return person, side + _LIMB_ALIASES[key[len(prefix) :]]
    return None
