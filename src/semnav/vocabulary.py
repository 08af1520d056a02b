"""The behavioural vocabulary of DESIGN.md section 4: eleven behaviours, ids 0..10.

Every module speaks these ids; raw cluster ids never leave perception.
"""

from __future__ import annotations

BEHAVIOURS: tuple[str, ...] = (
    "approach_bridge",
    "on_bridge",
    "exit_bridge",
    "along_building",
    "around_building",
    "past_building",
    "enter_intersection",
    "in_intersection",
    "exit_intersection",
    "open_space",
    "road",
)
(APPROACH_BRIDGE, ON_BRIDGE, EXIT_BRIDGE, ALONG_BUILDING, AROUND_BUILDING, PAST_BUILDING, ENTER_INTERSECTION,
 IN_INTERSECTION, EXIT_INTERSECTION, OPEN_SPACE, ROAD) = BEHAVIOURS  # the names, for code that means one of them
N_BEHAVIOURS = len(BEHAVIOURS)
BEHAVIOUR_ID: dict[str, int] = {name: i for i, name in enumerate(BEHAVIOURS)}

# Which landmark each behaviour belongs to; road and open space belong to none.
LANDMARK_OF: dict[str, str | None] = {
    "approach_bridge": "bridge",
    "on_bridge": "bridge",
    "exit_bridge": "bridge",
    "along_building": "building",
    "around_building": "building",
    "past_building": "building",
    "enter_intersection": "intersection",
    "in_intersection": "intersection",
    "exit_intersection": "intersection",
    "open_space": None,
    "road": None,
}

# Transitions a robot moving forward can make between adjacent regions (both directions
# where travel allows it). Used to validate plans and to judge which classification
# mistakes are tolerable (a neighbour in sequence) and which are not.
CONNECTORS = ("road", "open_space")  # ground between landmarks, belonging to none
TRANSITIONS: frozenset[tuple[str, str]] = frozenset(
    {
        ("approach_bridge", "on_bridge"),
        ("on_bridge", "exit_bridge"),
        *{("exit_bridge", c) for c in CONNECTORS},
        *{(c, "approach_bridge") for c in CONNECTORS},
        ("enter_intersection", "in_intersection"),
        ("in_intersection", "exit_intersection"),
        *{("exit_intersection", c) for c in CONNECTORS},
        *{(c, "enter_intersection") for c in CONNECTORS},
        ("exit_intersection", "enter_intersection"),
        ("exit_bridge", "enter_intersection"),
        ("exit_intersection", "approach_bridge"),
        *{(a, b) for a in ("along_building", "around_building", "past_building")
          for b in ("along_building", "around_building", "past_building") if a != b},
        *{(c, "past_building") for c in CONNECTORS},
        *{("past_building", c) for c in CONNECTORS},
        *{(c, "along_building") for c in CONNECTORS},
        *{("along_building", c) for c in CONNECTORS},
        ("road", "open_space"),
        ("open_space", "road"),
    }
)


def behaviour_id(name: str) -> int:
    """The id of a behaviour name, or a ValueError that lists the vocabulary."""
    try:
        return BEHAVIOUR_ID[name]
    except KeyError:
        raise ValueError(f"unknown behaviour {name!r}; expected one of {', '.join(BEHAVIOURS)}") from None


def are_adjacent(a: str, b: str) -> bool:
    """True when a and b are the same or one can follow the other in a forward traversal."""
    return a == b or (a, b) in TRANSITIONS or (b, a) in TRANSITIONS
