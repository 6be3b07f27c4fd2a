"""Scoring planners: the evaluation splits (the paper's tables) and task files such as the
real-request benchmark. Not part of the onboard runtime, which never imports it."""
