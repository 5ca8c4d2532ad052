"""The label sets a perception model predicts: target classes and part classes.

Labels are small integers: 0 is background in both maps, then the simulator's classes in
their declared order. Flipping an image left-right maps a part to its mirror part
(:data:`MIRROR_PARTS`), which training uses as an augmentation.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim import PartClass, TargetClass

__all__ = [
    "FRONT_BACK_PAIRS",
    "MIRROR_PARTS",
    "PAIR_SPLIT_M",
    "REAR_ONLY_PARTS",
    "SIM_CLASSES",
    "TARGET_LENGTH_M",
    "TARGET_PARTS",
    "UNIQUE_PART_CLASSES",
    "ClassSet",
]

BACKGROUND = "background"

MIRROR_PARTS: dict[str, str] = {
    "front-left-door": "front-right-door",
    "front-right-door": "front-left-door",
    "rear-left-door": "rear-right-door",
    "rear-right-door": "rear-left-door",
}
"""Part classes that swap under a left-right mirror image."""

FRONT_BACK_PAIRS: tuple[tuple[str, str], ...] = (
    ("hood", "trunk"),
    ("front-bumper", "rear-bumper"),
    ("windshield", "rear-window"),
    ("headlight", "tail-light"),
    ("front-left-door", "rear-right-door"),
    ("front-right-door", "rear-left-door"),
)
"""(front part, back part): the part classes that swap when a car is turned by 180 degrees.

The first of each pair sits at the car's front, the second at its back; a car seen the wrong
way round is labelled with every pair swapped.
"""

UNIQUE_PART_CLASSES: frozenset[str] = frozenset({
    "body", "hood", "front-bumper", "rear-bumper", "trunk", "tailgate", "bed",
    "front-left-door", "front-right-door", "rear-left-door", "rear-right-door",
    "windshield", "rear-window", "foundation",
})
"""Part classes that name exactly one part of a car or truck, so the class is the part name.

``roof`` is left out (a house has two roof parts); a learned segmenter reports
:attr:`planner.ports.Instance.part` only for these.
"""

REAR_ONLY_PARTS: frozenset[str] = frozenset({"tailgate", "bed"})
"""Part classes with no front counterpart that sit only at a vehicle's back (a truck's)."""

_VEHICLE_PARTS = frozenset({
    "body", "hood", "front-bumper", "rear-bumper", "front-left-door", "front-right-door",
    "rear-left-door", "rear-right-door", "windshield", "rear-window", "side-window", "roof",
    "wheel", "headlight", "tail-light",
})
TARGET_PARTS: dict[str, frozenset[str]] = {
    "car": _VEHICLE_PARTS | {"trunk"},
    "truck": _VEHICLE_PARTS | {"tailgate", "bed"},
    "house": frozenset({"foundation", "wall", "roof", "window", "door"}),
}
"""The part classes each target class is built of (the simulator's cars, trucks, houses)."""

TARGET_LENGTH_M: dict[str, float] = {"car": 4.4, "truck": 5.55}
"""Typical length of each vehicle class, metres (the middle of the simulator's range)."""

PAIR_SPLIT_M: dict[str, dict[str, float]] = {
    "car": {"hood": -0.1, "front-bumper": 0.0, "windshield": -0.2, "headlight": 0.0,
            "front-left-door": -0.05, "front-right-door": -0.05},
    "truck": {"front-bumper": 0.0, "windshield": 0.45, "headlight": 0.0,
              "front-left-door": 0.5, "front-right-door": 0.5},
}
"""Where along a vehicle's axis (metres ahead of its centre) each front/back pair (named by
its front member) divides: halfway between the two members in the simulator's vehicles. A
truck's cab, and so its doors and windows, sits ahead of its centre."""


@dataclass(frozen=True)
class ClassSet:
    """The two label sets of a model.

    Attributes
    ----------
    targets
        Target classes, label ``i + 1`` each (0: background).
    parts
        Part classes, label ``i + 1`` each (0: background).
    """

    targets: tuple[str, ...]
    parts: tuple[str, ...]

    @property
    def n_target_labels(self) -> int:
        """Target labels including background."""
        return len(self.targets) + 1

    @property
    def n_part_labels(self) -> int:
        """Part labels including background."""
        return len(self.parts) + 1

    @property
    def all_classes(self) -> tuple[str, ...]:
        """Target classes then part classes (the classes mIoU is taken over)."""
        return self.targets + self.parts

    def target_label(self, cls: str) -> int:
        """Label of a target class."""
        return self.targets.index(cls) + 1

    def part_label(self, cls: str) -> int:
        """Label of a part class."""
        return self.parts.index(cls) + 1

    def front_back_pairs(self) -> list[tuple[int, int]]:
        """Part labels ``(front, back)`` of :data:`FRONT_BACK_PAIRS` both in this set."""
        return [(self.part_label(a), self.part_label(b)) for a, b in FRONT_BACK_PAIRS
                if a in self.parts and b in self.parts]

    def mirror_lut(self) -> list[int]:
        """Part label -> label of its mirror image (itself for symmetric parts)."""
        lut = list(range(self.n_part_labels))
        for a, b in MIRROR_PARTS.items():
            if a in self.parts and b in self.parts:
                lut[self.part_label(a)] = self.part_label(b)
        return lut


SIM_CLASSES = ClassSet(tuple(c.value for c in TargetClass), tuple(c.value for c in PartClass))
"""The simulator's classes: what a model trained here predicts."""
