"""Stage II reply parsing, the vote and the deferral rules."""

from __future__ import annotations

import pytest

from readtheroom.errors import ParseError
from readtheroom.records import Action, Intent
from readtheroom.stage2.parsing import (
    analysis_intent,
    parse_action,
    parse_contradictions,
    parse_evidence,
    parse_intent,
    parse_timestamp,
    parse_verification,
)
from readtheroom.stage2.strategies import vote

GEMINI_ANALYSIS = """Okay, let me reason step by step about the person in the blue box.

**Answer:** The person's body language is initially closed (looking at the phone), but at the green-box moment they lift their head and look toward the camera, showing curiosity and a willingness to engage.

**Evidence:**
* [00:01] Looks down at phone, shoulders hunched.
* [00:02-00:03] Head turns toward the camera; box is green.
* [00:04] Slight smile, body orients toward the robot.
"""

NEGATIVE_ANALYSIS = """Answer: The person's body language shows they do not want to interact: they keep walking and avoid looking at the robot, showing disinterest.
Evidence: [00:00] walks past without turning the head
Evidence: [00:02] turns the shoulder away from the camera"""


def test_timestamps_and_evidence() -> None:
    assert parse_timestamp("01:05") == 65.0
    with pytest.raises(ParseError):
        parse_timestamp("1m5s")
    ev = parse_evidence(GEMINI_ANALYSIS)
    assert [e.t_s for e in ev] == [1.0, 2.0, 4.0]
    assert ev[1].t_end_s == 3.0 and ev[1].text.startswith("Head turns toward the camera")
    # the template's own "[mm:ss]" is not evidence
    assert parse_evidence("Evidence: [mm:ss] <brief micro-cues>") == ()


@pytest.mark.parametrize(
    ("text", "intent", "votes", "total"),
    [
        ("Overall intention: Interact (votes: 5/5)", Intent.INTERACT, 5, 5),
        ("overall intention: no intent to interact (votes: 4/5)", Intent.NO_INTENT, 4, 5),
        ("**Overall intention:** [Inconclusive] (votes: 3/5)", Intent.INCONCLUSIVE, 3, 5),
        ("Overall intention: Overall intention: Interact (votes: 4/5)", Intent.INTERACT, 4, 5),
        (
            "Final log:\n - [00:02] glance\nOverall intention: No Intent to Interact "
            "(rationale: keeps walking, never looks at the robot)",
            Intent.NO_INTENT,
            None,
            None,
        ),
        (
            "Overall intention: [Interact | No Intent to Interact | Inconclusive]\n"
            "...\nOverall Intention - Interact",
            Intent.INTERACT,
            None,
            None,
        ),
    ],
)
def test_parse_intent(text: str, intent: Intent, votes: int | None, total: int | None) -> None:
    v = parse_intent(text)
    assert (v.intent, v.votes, v.total) == (intent, votes, total)


def test_parse_intent_rationale_and_missing() -> None:
    v = parse_intent("Overall intention: Interact (rationale: sustained gaze and a wave)")
    assert v.rationale == "sustained gaze and a wave"
    with pytest.raises(ParseError, match="Overall intention"):
        parse_intent("The person seems nice.")
    with pytest.raises(ParseError):  # only the echoed template
        parse_intent("Overall intention: [Interact | No Intent to Interact | Inconclusive]")


@pytest.mark.parametrize(
    ("answer", "intent"),
    [
        (
            "The person's body language is relaxed and focused on their laptop, showing they are not paying attention to the robot.",
            Intent.NO_INTENT,
        ),
        (
            "The person continues walking past the robot without turning the head, showing no reaction to the robot's approach.",
            Intent.NO_INTENT,
        ),
        (
            "The person's body language: initially looking at the phone, then looks up toward the camera and smiles, showing curiosity and openness.",
            Intent.INTERACT,
        ),
        (
            "The person briefly glances at the robot but quickly turns away, showing ambiguous interest.",
            Intent.INCONCLUSIVE,
        ),
        (
            "The person waves at the robot and steps closer, showing a clear desire to interact.",
            Intent.INTERACT,
        ),
        ("She keeps typing on the laptop.", Intent.INCONCLUSIVE),  # a cue, no verdict
    ],
)
def test_analysis_intent_reads_the_showing_clause(answer: str, intent: Intent | None) -> None:
    assert analysis_intent(f"Answer: {answer}\nEvidence: [00:01] something") is intent


def test_analysis_intent_from_answer_text() -> None:
    assert analysis_intent(GEMINI_ANALYSIS) is Intent.INTERACT
    assert analysis_intent(NEGATIVE_ANALYSIS) is Intent.NO_INTENT
    assert (
        analysis_intent("Answer: It is unclear; the evidence is ambiguous.") is Intent.INCONCLUSIVE
    )
    assert analysis_intent(NEGATIVE_ANALYSIS + "\nOverall intention: Interact") is Intent.INTERACT
    assert analysis_intent("lorem ipsum") is None


@pytest.mark.parametrize(
    ("text", "action", "why"),
    [
        ("Approach to interact. The person waved.", Action.APPROACH, "The person waved."),
        (
            "**Decision:** Leave, do not interact\nJustification: they walked away and never looked.",
            Action.LEAVE,
            "they walked away and never looked.",
        ),
        (
            "decision: inconclusive, keep probing - the glance was brief.",
            Action.PROBE,
            "the glance was brief.",
        ),
        (
            "Sure! Given the log, the robot should **Approach to interact** since the person turned to it.",
            Action.APPROACH,
            "",
        ),
        (
            "Decision: 'Leave, do not interact'. The robot should not approach again.",
            Action.LEAVE,
            "",
        ),
    ],
)
def test_parse_action(text: str, action: Action, why: str) -> None:
    got, justification = parse_action(text)
    assert got is action
    if why:
        assert justification == why


def test_parse_action_failures() -> None:
    with pytest.raises(ParseError):
        parse_action("I am not sure what you mean.")
    echoed = (
        "output the appropriate robot action as either 'Approach to interact', "
        "'Leave, do not interact', or 'Inconclusive, Keep probing'.\nDecision: Keep probing."
    )
    assert parse_action(echoed)[0] is Action.PROBE


CONTRADICTIONS = """Here are the contradictions:
 - issue: whether the person looked at the robot at 00:02
   candidates:
   - analysis: 1
     quote: "turns head toward the camera"
   - analysis: 4
     quote: "never looks at the robot"
 - issue: overall intention
   candidates:
   - analysis: 2
     quote: "wants to interact"
   - analysis: 5
     quote: "no intent to interact"
"""


def test_parse_contradictions() -> None:
    cs = parse_contradictions(CONTRADICTIONS)
    assert [c.issue for c in cs] == [
        "whether the person looked at the robot at 00:02",
        "overall intention",
    ]
    assert [(c.analysis, c.quote) for c in cs[0].candidates] == [
        (1, "turns head toward the camera"),
        (4, "never looks at the robot"),
    ]
    assert parse_contradictions("contradictions: []") == ()
    assert parse_contradictions("All five analyses agree; no contradictions.") == ()
    with pytest.raises(ParseError):
        parse_contradictions("The video is nice.")


def test_parse_verification_unresolved() -> None:
    text = """contradictions:
 - issue: whether the person looked at the robot
   candidates:
   - analysis: 1
     quote: "turns head toward the camera"
     video_check: supported
     indicators: [nose and both eyes visible at 00:02]
   - analysis: 4
     quote: "never looks"
     video_check: refuted
 - resolution to the issue: the person looked at the robot at 00:02.
 - issue: whether the person smiled
   candidates:
   - analysis: 3
     quote: "smiles"
     video_check: inconclusive
 - resolution to the issue: inconclusive, the face is too small.
Final log (Verification):
 - [00:02] looks at the robot
 - [00:03] possible smile (inconclusive: face too small)
Overall intention: Interact (rationale: a clear look toward the robot)"""
    v = parse_verification(text)
    assert v.verdict.intent is Intent.INTERACT
    assert len(v.contradictions) == 2 and v.unresolved == 1
    assert v.contradictions[0].candidates[1].video_check == "refuted"
    assert [e.t_s for e in v.final_log] == [2.0, 3.0]


def test_vote_u_sc() -> None:
    yes, no, unsure = Intent.INTERACT, Intent.NO_INTENT, Intent.INCONCLUSIVE
    assert vote([yes] * 5) == (yes, 0.0, 1.0)
    winner, u, p = vote([yes, yes, yes, no, no])
    assert winner is yes and u == pytest.approx(0.4) and p == pytest.approx(0.6)
    winner, u, p = vote([no, no, no, no, yes])
    assert winner is no and u == pytest.approx(0.2) and p == pytest.approx(0.2)
    # Inconclusive and unparsed samples count in K but vote for no state.
    winner, u, _ = vote([yes, yes, unsure, None, no])
    assert winner is yes and u == pytest.approx(0.6)
    assert vote([yes, no, unsure, unsure])[0] is unsure
    assert vote([None, None])[:2] == (unsure, 1.0)
