"""The next session's window as an iCalendar file (RFC 5545) for the participant's calendar.

One event from when the session opens to when it closes, in UTC (a calendar
shows it in the participant's own time zone), with the return link as its URL and in its
description. Lines are folded at 75 octets and end in CRLF, as the RFC asks.
"""

from __future__ import annotations

import hashlib
from datetime import UTC, datetime

CALENDAR_MEDIA_TYPE = "text/calendar"
_FOLD_AT = 75


def _utc(moment: datetime) -> str:
    return moment.astimezone(UTC).strftime("%Y%m%dT%H%M%SZ")


def _escaped(text: str) -> str:
    """A TEXT value: backslash, semicolon, comma and newline escaped (RFC 5545 3.3.11)."""
    return text.replace("\\", "\\\\").replace(";", "\\;").replace(",", "\\,").replace("\n", "\\n")


def _folded(line: str) -> str:
    """``line`` cut into lines of at most 75 octets, each continuation starting with a space."""
    encoded = line.encode()
    parts: list[str] = []
    start, limit = 0, _FOLD_AT
    while len(encoded) - start > limit:
        end = start + limit
        while end > start and (encoded[end] & 0xC0) == 0x80:  # not inside a UTF-8 character
            end -= 1
        parts.append(encoded[start:end].decode())
        start, limit = end, _FOLD_AT - 1
    parts.append(encoded[start:].decode())
    return "\r\n ".join(parts)


def return_calendar(
    session: int, opens_at: datetime, closes_at: datetime, return_link: str, now: datetime
) -> str:
    """The iCalendar text of the window of ``session``, linking ``return_link``."""
    uid = hashlib.sha256(return_link.encode()).hexdigest()[:32]
    lines = [
        "BEGIN:VCALENDAR",
        "VERSION:2.0",
        "PRODID:-//teachlab//return visit//EN",
        "CALSCALE:GREGORIAN",
        "METHOD:PUBLISH",
        "BEGIN:VEVENT",
        f"UID:{uid}@teachlab",
        f"DTSTAMP:{_utc(now)}",
        f"DTSTART:{_utc(opens_at)}",
        f"DTEND:{_utc(closes_at)}",
        f"SUMMARY:{_escaped(f'Study: come back for session {session}')}",
        f"DESCRIPTION:{_escaped(f'Open your return link any time in this window: {return_link}')}",
        f"URL:{return_link}",
        "TRANSP:TRANSPARENT",
        "END:VEVENT",
        "END:VCALENDAR",
    ]
    return "".join(_folded(line) + "\r\n" for line in lines)
