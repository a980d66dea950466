"""The rule-based reader (dmloco_gym.language.units, reading): numbers, units, normalization and flags."""

from __future__ import annotations

import math
import re

import pytest

from dmloco_gym.language.reading import normalize_text, read_instruction
from dmloco_gym.language.units import parse_quantities
from dmloco_gym.language.vocabulary import GAIT_WORDS, LEG_PATTERN_PHRASES


@pytest.mark.parametrize(
    ("text", "value", "kind"),
    [
        ("at 2 km/h", 2 / 3.6, "linear"),
        ("at 2.5 kph", 2.5 / 3.6, "linear"),
        ("at 1 mph", 0.44704, "linear"),
        ("at 1.5 miles per hour", 1.5 * 0.44704, "linear"),
        ("at 2 ft/s", 0.6096, "linear"),
        ("at 1.5 fps", 1.5 * 0.3048, "linear"),
        ("at 1 foot per second", 0.3048, "linear"),
        ("at 30 cm per second", 0.3, "linear"),
        ("at 45 cm a second", 0.45, "linear"),
        ("at 500 mm/s", 0.5, "linear"),
        ("at 30 metres per minute", 0.5, "linear"),
        ("at 20 degrees per second", math.radians(20), "angular"),
        ("at 25 °/s", math.radians(25), "angular"),
        ("at 5 rpm", 5 * 2 * math.pi / 60, "angular"),
        ("at 0,5 m/s", 0.5, "linear"),
        ("at 7,5e-1 m/s", 0.75, "linear"),
        ("at 4.0E-1 m/s", 0.4, "linear"),
        ("at .6 m/s", 0.6, "linear"),
        ("at +0.5 m/s", 0.5, "linear"),
        ("at 1/4 m/s", 0.25, "linear"),
        ("at 1,000 m/s", 1000.0, "linear"),
        ("at nought point four metres per second", 0.4, "linear"),
        ("at thirty-five cm/s", 0.35, "linear"),
        ("at two tenths of a metre per second", 0.2, "linear"),
        ("at a third of a radian per second", 1 / 3, "angular"),
        ("at one and a half metres per second", 1.5, "linear"),
        ("at a thousand metres per second", 1000.0, "linear"),
        ("at minus zero point three m/s", -0.3, "linear"),
        ("for 5 seconds", 5.0, "duration"),
        ("slowly", 0.3, "vague"),
    ],
)
def test_each_unit_and_number_form_parses(text, value, kind):
    (quantity,) = parse_quantities(text)
    assert quantity.kind == kind
    assert quantity.value == pytest.approx(value, rel=1e-6)


@pytest.mark.parametrize("text", ["at inf m/s", "at 1e999 m/s", "at nan m/s", "at infinity m/s"])
def test_non_finite_numbers_are_read_as_such(text):
    (quantity,) = parse_quantities(text)
    assert not math.isfinite(quantity.value)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("ｔｒｏｔ ｆｏｒｗａｒｄ ａｔ ０．５ ｍ／ｓ", "trot forward at 0.5 m/s"),
        ("🚀🚀 Bound Forward at 0.6 m/s!!!", "bound forward at 0.6 m/s!"),
        ("**pace**... left???", "pace. left?"),
        ("trot—forward—at .6 m⁄s", "trot forward at .6 m/s"),
    ],
)
def test_formatting_is_normalized(text, expected):
    assert normalize_text(text) == expected


@pytest.mark.parametrize(
    ("text", "read_as"),
    [
        ("trto fowrard at 0.5 m/s", "trot forward at 0.5 m/s"),
        ("don't trot, bound forward instead", "bound forward"),
        ("trot forward at 0.5 m/s, no wait, pace forward at 0.5 m/s", "pace forward at 0.5 m/s"),
        ("go forward at 0.3 m/s, not backwards", "go forward at 0.3 m/s"),
        ("move forward with diagonal legs together", "move forward trotting"),
        ("trot forward at 0.5 knots", "trot forward at 0.2572 m/s"),
        ("trot forward at 2 km/h", "trot forward at 2 km/h"),  # km/h is in the corpus' language
        ("trot forward at 0,5 m/s", "trot forward at 0.5 m/s"),
        ("run at 0.6 m/s", "go forward at 0.6 m/s"),
        ("turn counter-clockwise right now while trotting", "turn counter-clockwise right now while trotting"),
    ],
)
def test_instructions_are_read_into_the_corpus_language(text, read_as):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    assert reading.text == read_as


@pytest.mark.parametrize(
    ("text", "flag"),
    [
        ("trot forward and backward", "contradiction"),
        ("strafe left and right while pacing", "contradiction"),
        ("spin clockwise and counterclockwise", "contradiction"),
        ("trot and bound forward", "contradiction"),
        ("stand still and go forward at 0.5 m/s", "contradiction"),
        ("go forward at 0.3 m/s and at 0.8 m/s", "contradiction"),
        ("gait=trot gait=bound vx=0.3", "contradiction"),
        ("trot forward at 1e999 m/s", "non_finite"),
        ("go infinitely fast", "non_finite"),
        ("gait=trot vx=nan", "non_finite"),
        ("gallop forward at 0.5 m/s", "unknown_gait"),
        ("canter to the left", "unknown_gait"),
        ("don't trot", "negated_only"),
    ],
)
def test_contradictions_and_unknowns_are_rejected_with_a_reason(text, flag):
    reading = read_instruction(text)
    assert reading.flag == flag
    assert reading.reason


def test_a_gallop_like_bound_is_a_bound_and_turns_are_not_strafes():
    assert read_instruction("do a gallop-like bound forward").flag is None
    reading = read_instruction("strafe left at 0.2 m/s while turning right at 0.1 rad/s")
    assert reading.flag is None and reading.directions == {"vy": 1, "wz": -1}


def test_structured_commands_are_read_exactly():
    assert read_instruction('{"gait": "bound", "vx": 0.5}').structured == (0.5, 0.0, 0.0, "bound")
    assert read_instruction("gait=trot, vx=0.3, vy=-0.2, wz=0.1").structured == (0.3, -0.2, 0.1, "trot")
    assert read_instruction("mode: pronk; speed: 0.3").structured == (0.3, 0.0, 0.0, "pronk")
    assert read_instruction("pronk mode: forward at 0.5 m/s").structured is None


def test_structured_commands_allow_end_punctuation_and_a_misspelt_gait():
    assert read_instruction("Mode trot speed=-0.45!").structured == (-0.45, 0.0, 0.0, "trot")
    assert read_instruction("mode pacnig omega=0.25").structured == (0.0, 0.0, 0.25, "pace")
    assert read_instruction("gait=gallop vx=0.3").flag == "unknown_gait"  # a typo is never of an unknown gait


def test_feet_in_a_speed_unit_are_no_leg_group():
    reading = read_instruction("amble backward at one point four feet per second")
    assert reading.flag is None, reading.reason
    assert "pronking" not in reading.text and "pacing" not in reading.text


# ---- regressions of the held-out check (issue 15); sentences of their own, not rows of the held-out files ----


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("at 3 mi/h", 3 * 0.44704),
        ("at 5 furlongs per hour", 5 * 201.1684 / 3600),
        ("at 1.5 knots", 1.5 * 1852 / 3600),
    ],
)
def test_units_pint_knows_are_converted(text, value):
    (quantity,) = parse_quantities(text)
    assert quantity.kind == "linear"
    assert quantity.value == pytest.approx(value, rel=1e-6)


def test_a_mile_per_hour_abbreviated_is_not_read_as_metres_per_second():
    reading = read_instruction("go backward at 3 mi/h")
    assert reading.flag is None, reading.reason
    assert reading.text == "go backward at 1.341 m/s"


@pytest.mark.parametrize(
    ("text", "unit"),
    [
        ("trot forward at 3 bananas per second", "bananas per second"),
        ("pace left at 0.4 m/blah", "m/blah"),
        ("walk backward at 2 nautical miles per hour", "nautical miles per hour"),
    ],
)
def test_a_speed_in_a_unit_that_cannot_be_converted_is_rejected_naming_it(text, unit):
    reading = read_instruction(text)
    assert reading.flag == "unknown_unit"
    assert unit in reading.reason


@pytest.mark.parametrize(
    ("text", "read_as"),
    [
        ("no bounding please, pace to the left", "pace to the left"),
        ("walk backward at 0.3 m/s, no turning", "walk backward at 0.3 m/s"),
        ("bound forward, no, pronk forward", "pronk forward"),
        ("trot forward, no faster than 0.6 m/s", "trot forward, no faster than 0.6 m/s"),
    ],
)
def test_a_no_before_a_word_negates_it_and_before_a_comma_corrects(text, read_as):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    assert reading.text == read_as


@pytest.mark.parametrize(
    ("text", "read_as"),
    [
        ("strafe right at 0.1 m/s, sorry, I meant left at 0.1 m/s", "left at 0.1 m/s"),
        ("pace backward, oops, I meant pronk backward", "pronk backward"),
        ("actually, pronk forward at 0.3 m/s", "pronk forward at 0.3 m/s"),
        ("forget pacing, trot left", "trot left"),
        ("forget about the spin, go backward at 0.2 m/s", "go backward at 0.2 m/s"),
        ("never mind bounding, pronk forward at 0.4 m/s", "pronk forward at 0.4 m/s"),
        ("pace left, never mind, trot left", "trot left"),
    ],
)
def test_correction_phrasings_keep_only_the_correction(text, read_as):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    assert reading.text == read_as


@pytest.mark.parametrize(
    ("text", "gait"),
    [
        ("move front-right and rear-left legs together, forward at 0.3 m/s", "trot"),
        ("front right and hind left feet at the same time, go forward", "trot"),
        ("front-right and rear-right feet together, go forward", "pace"),
        ("the left fore and left hind legs in sync, go forward", "pace"),
        ("fl and fr together, then the hind pair, go forward", "bound"),
        ("front pair first, followed by the hind pair, go forward", "bound"),
        ("both front paws together and then both rear paws, go forward", "bound"),
    ],
)
def test_two_feet_moving_together_name_the_gait_and_no_direction(text, gait):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    gerunds = {"trot": "trotting", "pace": "pacing", "bound": "bounding"}
    assert gerunds[gait] in reading.text
    assert [g for g in gerunds.values() if g in reading.text] == [gerunds[gait]]
    assert reading.directions == {"vx": 1}


def test_a_foot_name_alone_gives_no_sideways_direction():
    reading = read_instruction("lift the front left leg and walk forward")
    assert reading.flag is None and reading.directions == {"vx": 1}


@pytest.mark.parametrize(
    "text", ["trot backward at ∞ m/s", "go left at −∞ m/s", "turn right at infinity rad/s", "pronk at infinite speed"]
)
def test_infinity_in_any_spelling_is_rejected_as_non_finite(text):
    reading = read_instruction(text)
    assert reading.flag == "non_finite", reading.text


@pytest.mark.parametrize(
    ("text", "word"),
    [
        ("tölting to the right", "tolting"),
        ("galopping to the left", "galloping"),
        ("cantring forward at 0.3 m/s", "cantering"),
        ("do a foxtrot to the left", "foxtrot"),
        ("loping backward", "loping"),
        ("prancing backward at 0.2 m/s", "prancing"),
        ("waddling to the right", "waddling"),
        ("slither left slowly", "slither"),
        ("skip backwards at 0.2 m/s", "skip"),
    ],
)
def test_unknown_gaits_and_gaitless_verbs_are_rejected_never_mapped(text, word):
    reading = read_instruction(text)
    assert reading.flag == "unknown_gait"
    assert repr(word) in reading.reason


@pytest.mark.parametrize(
    "text", ["skip the turn, trot forward", "walk to the center at 0.3 m/s", "go forward up the slope"]
)
def test_words_near_unknown_gaits_are_not_rejected(text):
    assert read_instruction(text).flag is None


@pytest.mark.parametrize(
    ("text", "gait", "directions"),
    [
        ("walk forward with the hind legs touching down together, then the front legs", "bound", {"vx": 1}),
        ("both left feet step at once and both right feet step at once, go ahead", "pace", {"vx": 1}),
        ("sidestep right keeping the left pair of legs and the right pair in sync", "pace", {"vy": -1}),
        ("back up at 0.2 m/s moving the legs on the same side as one", "pace", {"vx": -1}),
        ("advance slowly with the diagonal pairs alternating", "trot", {"vx": 1}),
        ("couple front-left with rear-right as you go forward", "trot", {"vx": 1}),
    ],
)
def test_leg_groups_name_the_gait_and_their_sides_are_no_directions(text, gait, directions):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    gerunds = {"trot": "trotting", "pace": "pacing", "bound": "bounding"}
    assert [g for g in gerunds.values() if g in reading.text] == [gerunds[gait]]
    assert reading.directions == directions


def test_leg_groups_of_two_gaits_are_a_contradiction():
    reading = read_instruction("front legs together and all four feet together, go forward")
    assert reading.flag == "contradiction" and "two gaits" in reading.reason


@pytest.mark.parametrize(
    ("text", "read_as"),
    [
        ("go not backward but forward at 0.4 m/s", "go forward at 0.4 m/s"),
        ("pronk, not to the left but to the right", "pronk, to the right"),
    ],
)
def test_not_x_but_y_keeps_y(text, read_as):
    assert read_instruction(text).text == read_as


@pytest.mark.parametrize(
    ("text", "word"),
    [("tracking forward at 0.3 m/s", "tracking"), ("pairing up the legs, go forward", "pairing")],
)
def test_english_words_are_not_taken_for_distant_or_unknown_gait_typos(text, word):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    assert word in reading.text


@pytest.mark.parametrize(
    ("text", "kinds"),
    [
        ("bound fwd 0.4 yaw left 0.1", ["linear", "angular"]),
        ("spin cw 0.3", ["angular"]),
        ("trot: backward 0.2, turn 0.4", ["linear", "angular"]),
        ("strafe right 0.3", ["linear"]),
    ],
)
def test_a_bare_number_takes_the_unit_of_the_motion_word_before_it(text, kinds):
    assert [q.kind for q in read_instruction(text).quantities] == kinds


@pytest.mark.parametrize(
    ("text", "flag"),
    [
        ("pace ahead at 0.4 m/s while remaining completely still", "contradiction"),
        ("walk forward in a tripod gait", "unknown_gait"),
        ("use a crawling gait to the left", "unknown_gait"),
        ("try the ripple gait, forward", "unknown_gait"),
    ],
)
def test_more_rejections(text, flag):
    assert read_instruction(text).flag == flag


def test_at_a_crawl_is_a_speed_not_a_gait():
    assert read_instruction("pace forward at a crawl").flag is None


@pytest.mark.parametrize(
    ("gait", "phrase"),
    [
        (gait, phrase)
        for gait, words in GAIT_WORDS.items()
        for phrase in (*words.verbs, *words.gerunds, *words.nouns)
        if " " in phrase or "-" in phrase
    ],
)
def test_every_gait_name_of_several_words_names_its_gait(gait, phrase):
    reading = read_instruction(f"go forward with {phrase} please" if phrase.startswith("a") else f"{phrase} forward")
    assert reading.flag is None, reading.reason
    assert reading.gait == gait, reading.text


def test_a_gait_phrase_after_a_negated_gait_is_the_gait_and_beside_another_a_contradiction():
    assert read_instruction("never mind pacing, jump on all fours sideways to the right").gait == "pronk"
    assert read_instruction("trot forward while jumping on all fours").flag == "contradiction"


@pytest.mark.parametrize(
    ("gait", "phrase"), [(gait, phrase) for gait, phrases in LEG_PATTERN_PHRASES.items() for phrase in phrases]
)
def test_every_leg_pattern_of_the_corpus_is_read_as_its_gait(gait, phrase):
    reading = read_instruction(f"go forward {phrase} please")
    assert reading.flag is None, reading.reason
    assert reading.gait == gait, reading.text
    assert re.sub(r"\s+", " ", reading.text) == f"go forward {GAIT_WORDS[gait].gerunds[0]} please"


@pytest.mark.parametrize(
    ("text", "structured"),
    [
        ("trot; vx:-0.15", (-0.15, 0.0, 0.0, "trot")),
        ("Bound; side=-0.3!", (0.0, -0.3, 0.0, "bound")),
        ("prnk; wz:0.15", (0.0, 0.0, 0.15, "pronk")),
        ("pacing lateral=-0.4", (0.0, -0.4, 0.0, "pace")),
        ("trot: fwd 0.3, yaw 0.2", (0.3, 0.0, 0.2, "trot")),
    ],
)
def test_a_gait_word_before_key_value_pairs_is_the_gait_pair(text, structured):
    assert read_instruction(text).structured == pytest.approx(structured)


@pytest.mark.parametrize("text", ["trot forward slowly", "pace turn left", "bound left 0.3 m/s"])
def test_a_sentence_starting_with_a_gait_is_no_structured_command(text):
    assert read_instruction(text).structured is None


@pytest.mark.parametrize(
    ("text", "gait"),
    [("yaw right with an ambble", "pace"), ("do it while stoting", "pronk"), ("let's lepa forward", "bound")],
)
def test_typos_of_gait_synonyms_are_corrected_to_them(text, gait):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    assert reading.gait == gait


def test_an_english_word_one_letter_from_a_gait_synonym_stays():
    assert "ample" in read_instruction("trot forward at an ample speed").text


@pytest.mark.parametrize(
    ("text", "directions"),
    [
        ("walk in reverse 3.00 feet per second", {"vx": -1}),
        ("go in position with a pacing gait", {}),
        ("move without going anywhere with a trot", {}),
        ("okay, just advance now", {"vx": 1}),
    ],
)
def test_direction_and_standing_still_phrases(text, directions):
    reading = read_instruction(text)
    assert reading.flag is None, reading.reason
    assert reading.directions == directions
