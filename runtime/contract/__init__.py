"""The one conversation contract shared by datagen, train and the runtime.

Inputs are the fields `<history>`, `<user>`, `<vision>`, `<feasibility>` and `<state>` (the robot's
own location and what it holds), in one user turn. The output is the assistant turn `<robot>: R`,
where R is either a plan in API syntax (`go(dining_table), pick(apple)`) or a message to the
person. It is pure text, split by concern: `inputs`, `render` (training text and runtime prompts are the
same bytes by construction), `grammar` (the reply, parsed and checked against a scene), `rules`
(what the inputs imply for the reply), `messages` and `round` (all of a round's rules in one
object for the decoder). Everything is re-exported here: `from runtime import contract as C`.
"""

from inteliplan.runtime.contract.grammar import (  # noqa: F401
    Action,
    Message,
    Plan,
    Reply,
    Vocabulary,
    parse_reply,
    plan_problems,
    render_reply,
    validate_plan,
)
from inteliplan.runtime.contract.inputs import (  # noqa: F401
    FIELDS,
    IDENT_RE,
    MAX_USER_CHARS,
    REPLY_PREFIX,
    Instance,
    PromptInputs,
    RobotState,
    Sighting,
    Turn,
)
from inteliplan.runtime.contract.messages import (  # noqa: F401
    FAILURE_CATEGORIES,
    FailureReport,
    classify_message,
    msg_action_failed,
    msg_candidates,
    msg_not_seen,
    msg_nothing_in_category,
    msg_several,
    msg_unknown,
    msg_unreachable,
    reply_messages,
)
from inteliplan.runtime.contract.render import (  # noqa: F401
    build_messages,
    check_user_text,
    render_chat,
    render_feasibility,
    render_history,
    render_prompt,
    render_state,
    render_user_turn,
    render_vision,
    sanitize_text,
    split_training_text,
    strip_forged_fields,
    system_message,
    system_skills,
    user_turn_problem,
)
from inteliplan.runtime.contract.rules import (  # noqa: F401
    RoundPlaces,
    asks_delivery,
    asks_disposal,
    binned_for_speaker,
    chosen_instances,
    first_request,
    mentioned_locations,
    named_side,
    names_destination,
    plan_objects,
    required_objects,
    round_places,
    round_texts,
    unchosen_instances,
    undecided_candidates,
    unreachable_objects,
)
