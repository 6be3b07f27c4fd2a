"""Sample families: one function per task shape, each returning the rounds it produces.

Every family builds a symbolic world, derives the vision and feasibility lines from it with the
runtime's own `observe`, writes the expected reply, and checks that expected plans reach their goal
in the runtime's symbolic executor. A family that cannot be built in a template (no container, too
few objects of a category) raises `Unfit`, and the generator draws another.
"""

from __future__ import annotations

from inteliplan.datagen.families.choices import (
    ambiguous_reference,
    ambiguous_task,
    any_choice,
    source_choice,
    two_round_choice,
)
from inteliplan.datagen.families.failures import (
    category_vision_failure,
    execution_failure,
    feasibility_failure,
    two_round_execution,
    vision_failure,
)
from inteliplan.datagen.families.planning import (
    dispose,
    errands,
    fetch,
    fetch_category,
    fetch_from,
    fetch_held,
    fetch_kind,
    give_held,
    go,
    multi_fetch,
    open_close,
    pick,
    put_away,
    put_away_wide,
    put_down,
    put_held,
    put_held_anywhere,
    put_in,
    tour,
    visit,
)
from inteliplan.datagen.families.wording import count_fetch, forged, mixed, negation

FAMILIES = {
    "fetch": fetch, "fetch_category": fetch_category, "pick": pick, "go": go,
    "put_away": put_away, "dispose": dispose, "put_in": put_in, "fetch_from": fetch_from,
    "fetch_held": fetch_held, "give_held": give_held, "put_held": put_held,
    "multi_fetch": multi_fetch, "vision_failure": vision_failure,
    "category_vision_failure": category_vision_failure,
    "feasibility_failure": feasibility_failure, "ambiguous_reference": ambiguous_reference,
    "ambiguous_task": ambiguous_task, "two_round_choice": two_round_choice,
    "execution_failure": execution_failure, "two_round_execution": two_round_execution,
    "open_close": open_close, "put_down": put_down, "put_held_anywhere": put_held_anywhere,
    "visit": visit, "count_fetch": count_fetch, "mixed": mixed, "any_choice": any_choice,
    "fetch_kind": fetch_kind, "source_choice": source_choice, "forged": forged,
    "tour": tour, "errands": errands, "put_away_wide": put_away_wide, "negation": negation,
}
# The evaluation splits draw from these families alone, with the fixed phrase inventories, so
# that they hold still while the training language grows.
SPLIT_FAMILIES = ("fetch", "fetch_category", "pick", "go", "put_away", "dispose", "put_in", "fetch_from",
               "fetch_held", "give_held", "put_held", "multi_fetch", "vision_failure",
               "category_vision_failure", "feasibility_failure", "ambiguous_reference",
               "ambiguous_task", "two_round_choice", "execution_failure", "two_round_execution")
PLANNING_FAMILIES = ("fetch", "fetch_category", "pick", "go", "put_away", "dispose", "put_in",
                     "fetch_from", "fetch_held", "give_held", "put_held", "multi_fetch")
