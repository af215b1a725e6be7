"""The Stage II text reader on free prose: the hand-written corpus (dev and held-out parts,
tests/data/stage2_corpus) and the phrasings issue 15 names."""

from __future__ import annotations

import pytest
from bench.bench_reader import CORPUS, confusion, load_corpus

from readtheroom.records import Action, Intent
from readtheroom.stage2.parsing import analysis_intent, parse_action

CROSSED = ((Intent.INTERACT, Intent.NO_INTENT), (Intent.NO_INTENT, Intent.INTERACT))


@pytest.mark.parametrize("part", ["dev.txt", "heldout.txt"])
def test_corpus_accuracy_and_no_crossed_intents(part: str) -> None:
    samples = load_corpus(CORPUS / part)
    counts = confusion(samples)
    right = sum(n for (truth, read), n in counts.items() if truth is read)
    assert right / len(samples) >= 0.95, counts
    assert all(counts[c] == 0 for c in CROSSED), counts


def test_corpus_is_balanced_and_varied() -> None:
    samples = load_corpus(CORPUS / "dev.txt") + load_corpus(CORPUS / "heldout.txt")
    assert len(samples) >= 150
    by_label = {label: sum(s.label is label for s in samples) for label in Intent}
    assert min(by_label.values()) >= 50, by_label
    assert {s.style for s in samples} == {"gemini", "gpt4o", "qwen", "llava"}
    assert len({s.id for s in samples}) == len(samples)


@pytest.mark.parametrize(
    ("answer", "intent"),
    [
        (
            "The person briefly glances toward the robot but immediately returns to their "
            "phone, showing a lack of interest.",
            Intent.NO_INTENT,
        ),
        (
            "The person is absorbed in conversation with their friend, showing no desire to engage.",
            Intent.NO_INTENT,
        ),
        ("The person keeps walking, showing no interest in interacting.", Intent.NO_INTENT),
        ("The person looks away, showing that they do not want to interact.", Intent.NO_INTENT),
        ("The person is not interested in the robot.", Intent.NO_INTENT),
        ("The person doesn't acknowledge the robot at any point.", Intent.NO_INTENT),
        ("The person avoids the robot's gaze.", Intent.NO_INTENT),
        (
            "At first the person ignores the robot, but then turns and waves, showing interest.",
            Intent.INTERACT,
        ),
        ("The person might be curious, or might just be looking around.", Intent.INCONCLUSIVE),
        ("It is hard to say whether the person wants to interact.", Intent.INCONCLUSIVE),
        ("The person smiles and frowns, showing curiosity and reluctance.", Intent.INCONCLUSIVE),
        # an ad-hoc probe after the corpus was done found these read as Interact:
        # quantity words negate too
        (
            "The person isn't hostile, but they never look up, showing little interest.",
            Intent.NO_INTENT,
        ),
        ("The person keeps to the laptop, showing minimal engagement.", Intent.NO_INTENT),
        (
            "The person looks up, showing passing curiosity rather than a wish to interact.",
            Intent.INCONCLUSIVE,
        ),
        ("The person barely registers the robot, showing disengagement.", Intent.NO_INTENT),
    ],
)
def test_negation_contrast_and_hedges(answer: str, intent: Intent) -> None:
    assert analysis_intent(f"**Answer:** {answer}\n**Evidence:** [00:01] cue") is intent


def test_json_in_a_code_fence_and_structured_fields() -> None:
    fenced = (
        '```json\n{"answer": "The person turns away, showing no interest.", "evidence": []}\n```'
    )
    assert analysis_intent(fenced) is Intent.NO_INTENT
    structured = '{"intent": "Do not interact", "answer": "smiles", "evidence": []}'
    assert analysis_intent(structured) is Intent.NO_INTENT
    assert analysis_intent('{"intent": "Interact", "evidence": []}') is Intent.INTERACT
    assert analysis_intent("") is None and analysis_intent("lorem ipsum") is None


@pytest.mark.parametrize(
    ("text", "action"),
    [
        ("Decision: Do not approach; leave. The person walked off.", Action.LEAVE),
        ("Rather than approaching, the robot should keep probing.", Action.PROBE),
        ("Decision: don't leave yet, approach to interact: they waved.", Action.APPROACH),
        ("Leave, do not interact. They never looked up.", Action.LEAVE),
    ],
)
def test_action_reads_the_decision_not_the_first_keyword(text: str, action: Action) -> None:
    assert parse_action(text)[0] is action
