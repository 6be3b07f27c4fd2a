"""InteLiPlan: an interactive, lightweight LLM planner for domestic mobile manipulators."""

__version__ = "0.1.0"
