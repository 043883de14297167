"""A short study with a questionnaire of every item kind at each place: start, between, end."""

from __future__ import annotations

from pathlib import Path

STUDY = """
skills = ["S1", "S2"]
points_per_trial = 2

[[phases]]
skill = "S1"

[[phases]]
skill = "S2"

[[questionnaires]]
name = "about"
title = "About you"
at = "start"

[[questionnaires.items]]
name = "hand"
kind = "single_choice"
text = "Which hand do you write with?"
options = ["Right", "Left", "Both"]

[[questionnaires.items]]
name = "languages"
kind = "multiple_choice"
text = "Which programming languages have you used?"
options = ["Python", "C", "None of these"]

[[questionnaires.items]]
name = "robots"
kind = "likert"
text = "How much experience do you have with robots?"
points = 5
low_label = "None"
high_label = "A great deal"

[[questionnaires.items]]
name = "age"
kind = "number"
text = "How old are you?"
min = 18
max = 99
unit = "years"
integer = true

[[questionnaires.items]]
name = "remark"
kind = "text"
text = "Anything else?"
max_length = 20
required = false

[[questionnaires]]
name = "load"
title = "How was it?"
after_phase = 1

[[questionnaires.items]]
name = "mental"
kind = "likert"
text = "Mental Demand"
points = 21
min = 0
max = 100
low_label = "Very Low"
high_label = "Very High"

[[questionnaires]]
name = "goodbye"
title = "Last question"
at = "end"

[[questionnaires.items]]
name = "again"
kind = "single_choice"
text = "Would you take part again?"
options = ["Yes", "No"]
"""

#: Valid answers to each questionnaire of STUDY.
ANSWERS = {
    "about": {"hand": "Left", "languages": ["C", "Python"], "robots": 2, "age": 30},
    "load": {"mental": 55},
    "goodbye": {"again": "Yes"},
}


def write_study(directory: Path) -> Path:
    path = directory / "questionnaires.toml"
    path.write_text(STUDY, encoding="utf-8")
    return path
