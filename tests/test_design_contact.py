"""``[consent] contact``: who a participant can ask, an email address or a sentence."""

from __future__ import annotations

import pytest

from app.design import DesignError, default_design, parse_design


def test_the_contact_is_an_email_address_or_a_sentence() -> None:
    email = parse_design('[consent]\ncontact = " teachlab@lab.example.org "\n')
    assert email.contact == "teachlab@lab.example.org"
    assert email.consent.contact_email == "teachlab@lab.example.org"
    sentence = parse_design('[consent]\ncontact = "Dr Jane Roe (jroe@lab.example.org)"\n')
    assert sentence.contact == "Dr Jane Roe (jroe@lab.example.org)"
    assert sentence.consent.contact_email is None
    assert default_design().contact is None


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('sigma = 0.1\n[consent]\ncontact = "  "\n', "line 3: consent.contact: must say who"),
        ("[consent]\ncontact = 3\n", "line 2: consent.contact: Input should be a valid string"),
        ('[consent]\ncontakt = "x@y.org"\n', "line 2: consent.contakt: Extra inputs"),
    ],
)
def test_a_wrong_contact_is_refused_with_its_key_and_line(text: str, reason: str) -> None:
    with pytest.raises(DesignError, match=reason):
        parse_design(text)
