"""A bot's answers to a questionnaire: random, and valid for every item.

The items are those ``GET /api/participants/me`` sends in a questionnaire step (the study
file's, as JSON). An optional item is left out now and then, as people do.
"""

from __future__ import annotations

import string
from typing import Any

import numpy as np

# How often a bot skips an optional item.
SKIP_OPTIONAL = 0.3


def _random_answer(item: dict[str, Any], rng: np.random.Generator) -> Any:
    kind = item["kind"]
    if kind == "single_choice":
        return str(rng.choice(item["options"]))
    if kind == "multiple_choice":
        options = item["options"]
        lowest = 1 if item["required"] else 0
        count = int(rng.integers(lowest, len(options) + 1))
        return [str(option) for option in rng.choice(options, size=count, replace=False)]
    if kind == "likert":
        return int(rng.choice(item["values"]))
    if kind == "number":
        low, high = item["min"], item["max"]
        if item["integer"]:
            return int(rng.integers(int(np.ceil(low)), int(np.floor(high)) + 1))
        return float(rng.uniform(low, high))
    if kind == "text":
        length = int(rng.integers(1, min(item["max_length"], 40) + 1))
        return "".join(rng.choice(list(string.ascii_lowercase + " "), size=length)).strip() or "a"
    raise ValueError(f"a bot cannot answer an item of kind {kind!r}")


def random_answers(items: list[dict[str, Any]], rng: np.random.Generator) -> dict[str, Any]:
    """One valid answer per item (an optional one sometimes skipped), by item name."""
    answers: dict[str, Any] = {}
    for item in items:
        if not item["required"] and rng.random() < SKIP_OPTIONAL:
            continue
        answers[item["name"]] = _random_answer(item, rng)
    return answers
