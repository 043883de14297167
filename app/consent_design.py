"""The ``[consent]`` table of the study file: what the participant is told about the study.

``contact`` is who a participant can turn to: an email address or a sentence ("Dr Jane Roe,
Robotics Lab, +49 30 1234567"). The pages that end a participant's way in the study (an
invalid return link, the end of a study) name it, so nobody is left with an error and no
one to ask.
"""

from __future__ import annotations

import re

from pydantic import BaseModel, ConfigDict, Field, field_validator

# One address and nothing else: such a contact is written as a mailto: link.
EMAIL = re.compile(r"^[^@\s<>\"]+@[^@\s<>\"]+\.[^@\s<>\"]+$")
CONTACT_MAX_LENGTH = 300


class ConsentDesign(BaseModel):
    """The ``[consent]`` table."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    contact: str | None = Field(
        default=None,
        max_length=CONTACT_MAX_LENGTH,
        description="Who participants can contact about the study: an email address or a "
        "sentence; the error pages and the end of the study name it.",
    )

    @field_validator("contact")
    @classmethod
    def _not_blank(cls, contact: str | None) -> str | None:
        if contact is not None and not contact.strip():
            raise ValueError("must say who to contact (an email address or a sentence), got ''")
        return None if contact is None else contact.strip()

    @property
    def contact_email(self) -> str | None:
        """The contact when it is a single email address (the pages link it), else None."""
        if self.contact is not None and EMAIL.match(self.contact):
            return self.contact
        return None
