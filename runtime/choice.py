"""The ambiguity policy: what the robot does when a request names a kind and vision finds several
things of it ("bring me a drink" with a coke and a water bottle about).

- `ask` (the paper's behaviour, Table I): the planner asks which one, and the person answers.
- `choose` (SayCan's protocol, where a plan for any fitting object counts): the robot takes one
  candidate (or as many as the request counts) before the planner sees the round, and says
  which. First the one the request's words fit best ("a cold drink": a candidate with the
  attribute `cold`), then one it can reach, then the nearest to where it stands (the template's
  `world.json`, base stand to base stand), then the one vision listed first. Where the request's
  words name what a candidate is like and none of them has it, it still asks.

The planner sees the chosen candidate as the kind's only one, which the training data plans for
without a question ("drink: 1 candidate"). An object seen several times ("the cup", two cups)
keeps its question: its instances differ only by where they stand, which the person knows best.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from inteliplan.runtime.contract import PromptInputs, Sighting
from inteliplan.runtime.contract.request import adjectives_before, content_words, read, read_cues, sent_to
from inteliplan.runtime.contract.rules import chosen_instances, first_request, round_texts
from inteliplan.runtime.errors import ConfigError
from inteliplan.runtime.grounding import described_by, tells_apart
from inteliplan.runtime.language import Language
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import AMBIGUITY, Template, per_template

Closest = Callable[[str, list[str]], "str | None"]  # (request, object names) -> the one it means


@dataclass(frozen=True)
class Choice:
    """One kind's candidates the robot took (one, or as many as the request counts), and the
    others it left."""

    kind: str
    taken: tuple[str, ...]
    others: tuple[str, ...]

    def message(self, lang: Language) -> str:
        taken = lang.join([lang.say("the_thing", obj=t) for t in self.taken])
        return lang.say("chose", kind=self.kind.replace("_", " "), taken=taken,
                        others=lang.messages["list_separator"].join(self.others))


def check_policy(policy: str) -> str:
    if policy not in AMBIGUITY:
        raise ConfigError(f"ambiguity: expected one of {', '.join(AMBIGUITY)}, got {policy!r}")
    return policy


def choose_candidates(inputs: PromptInputs, template: Template, counts: dict[str, int] | None = None,
                      closest: Closest | None = None) -> tuple[PromptInputs, tuple[Choice, ...]]:
    """The round's inputs with one candidate taken for each kind the person has not decided, and
    what was taken; where the task counts a kind ("two drinks", `counts`), that many, which the
    rules then require (`contract.chosen_instances`). Untouched: a kind the person chose from, one
    the task asks all of ("all the drinks"), one with no more candidates than asked for, and one
    whose candidates all lie out of reach (the planner says so). `closest` (a sentence encoder's,
    `Guesser.closest`) ranks the candidates the request's words fit equally well by what the
    request means ("something soothing to drink": the tea), where it tells them apart."""
    if read_cues(first_request(inputs), template.lang).every:
        return inputs, ()
    decided = chosen_instances(inputs, template)
    reach = dict(inputs.feasibility)
    texts = round_texts(inputs)
    words = content_words(" ".join(texts), template) - _ruled_out_words(texts, template)
    vision, dropped, choices = [], set(), []
    adjectives = adjectives_before(read(first_request(inputs), template))
    for s in inputs.vision:
        n = (counts or {}).get(s.name, 1)
        if (not s.is_category or len(s.instances) <= n or s.name in decided
                or all(reach.get(i.name) is False for i in s.instances)):
            vision.append(s)
            continue
        taken = _take(s, words, adjectives, reach, inputs, template, n, closest)
        if not taken:
            vision.append(s)
            continue
        left = tuple(o.name for o in s.instances if o not in taken)
        vision.append(replace(s, instances=taken))
        dropped |= set(left)
        choices.append(Choice(s.name, tuple(i.name for i in taken), left))
    if not choices:
        return inputs, ()
    kept = {i.name for s in vision for i in s.instances}
    feasibility = tuple((n, f) for n, f in inputs.feasibility if n not in dropped or n in kept)
    return replace(inputs, vision=tuple(vision), feasibility=feasibility), tuple(choices)


def _take(s: Sighting, words: frozenset[str], adjectives: dict[str, str], reach: dict, inputs: PromptInputs,
          template: Template, n: int, closest: Closest | None) -> tuple:
    """The `n` candidates to take, best first; none where the request describes its thing and
    no candidate fits (the robot asks). The encoder is asked only where it can decide."""
    if not _may_fit(s, adjectives, template):
        return ()
    own = template.kinds().get(s.name)
    wanted = words - content_words(" ".join(own.phrases) if own else s.name, template)  # "cold" of "a cold drink"
    fits = [len(wanted & described_by(base_name(i.name), template)) for i in s.instances]
    if max(fits) == 0 and wanted & _describing_words(template):
        return ()
    meant = _meant(s, fits, first_request(inputs), closest) if wanted else None
    return _best(s, fits, reach, inputs.state.location, template, n, meant, _sent_there(s, inputs, template))


def _sent_there(s: Sighting, inputs: PromptInputs, template: Template) -> str | None:
    """The place the request sends the kind to by a word of sending ("bring the chips to the
    table"): a candidate standing there already is the last to take, as moving it does nothing."""
    request = read(first_request(inputs), template)
    there = request.parts.targets.get(s.name)
    return there if there in sent_to(request) else None


def _meant(s: Sighting, fits: list[int], text: str, closest: Closest | None) -> str | None:
    """The object the request means, of the candidates its words fit best (`fits`), where the
    sentence encoder tells them apart; asked only for a request with words beside the kind's own
    ("bring me a drink" leaves the choice to reach and distance)."""
    top = [base_name(i.name) for i, k in zip(s.instances, fits, strict=True) if k == max(fits)]
    return closest(text, top) if closest is not None and len(set(top)) > 1 else None


def _best(s: Sighting, fits: list[int], reach: dict, here: str, template: Template, n: int,
          meant: str | None, there: str | None = None) -> tuple:
    """The `n` candidates best first: the most of the request's words fitting (`fits`), then the
    one it means, then one not already where the request sends it (`there`), one in reach, one
    where the robot stands, the nearest, vision's order."""
    stands = _stand_points(template)

    def rank(k: int):
        i = s.instances[k]
        far = math.dist(stands[here], stands[i.location]) if here in stands and i.location in stands else math.inf
        return (-fits[k], base_name(i.name) != meant, i.location == there,
                {True: 0, None: 1, False: 2}[reach.get(i.name)], i.location != here, far, k)

    return tuple(s.instances[k] for k in sorted(range(len(s.instances)), key=rank)[:n])


def _may_fit(s: Sighting, adjectives: dict[str, str], template: Template) -> bool:
    """Whether a candidate may be what the request's word before the kind describes: a word
    that tells the template's objects apart ("yellow": the yellow sponge) must describe one of
    them ("the yellow fruit", with an apple and an orange about, asks); a word that describes no
    object ("a quick bite") rules none out. The episode has left such a kind only the candidates
    the word describes (`grounding.only_described`); this holds for inputs made otherwise."""
    said = adjectives.get(s.name)
    if said is None or not tells_apart(said, template):
        return True
    return any(said in described_by(base_name(i.name), template) for i in s.instances)


def _ruled_out_words(texts, template: Template) -> frozenset[str]:
    """The words of the kinds the person ruled out ("I don't want anything salty": `salty`), which
    say what the thing is not like, not what it is."""
    ruled = frozenset().union(*(read(t, template).excluded for t in texts))
    if not ruled:
        return frozenset()
    return frozenset().union(*(content_words(" ".join((name.replace("_", " "), *kind.phrases)), template)
                               for name, kind in template.kinds().items()
                               if template.members(name) and set(template.members(name)) <= ruled))


@per_template
def _describing_words(template: Template) -> frozenset[str]:
    """Words that say what a thing is like: the attributes' own names ("cold", "fizzy")."""
    return content_words(" ".join(a.replace("_", " ") for a in template.attributes), template)


@per_template
def _stand_points(template: Template) -> dict[str, tuple[float, float]]:
    """Where the base stands for each location (world.json); none for a template without one,
    which then ranks by reach and by vision's order alone."""
    from inteliplan.runtime.sim.layout import load_layout  # plain JSON: no MuJoCo import

    if not (template.folder / "world.json").is_file():
        return {}
    layout = load_layout(template.folder, tuple(template.locations))
    return {n: f.stand_pose()[:2] for n, f in layout.furniture.items()}
