"""The participant pages' languages: message catalogs, the choice of language, numbers.

The pages are written in English (the catalogs' msgids); every other language is a
gettext catalog ``app/locale/<language>/LC_MESSAGES/messages.po``. A catalog is compiled
from its ``.po`` file in memory, with Babel, the first time it is needed (a few
milliseconds), so there is no compiled ``.mo`` file to build, commit or forget to rebuild:
the ``.po`` file a translator edits is what the server uses, after a plain
``pip install -e .`` as in the Docker image. An entry marked fuzzy (unsure) is left out,
so its English msgid shows until a translator confirms it.

Extraction (``babel.cfg``): ``pybabel extract -F babel.cfg -k N_ -c TRANSLATORS: -o
app/locale/messages.pot .``; the README says how a lab adds a language.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path

from babel.core import Locale, UnknownLocaleError
from babel.lists import format_list
from babel.messages.mofile import write_mo
from babel.messages.pofile import read_po
from babel.numbers import format_decimal
from babel.support import NullTranslations, Translations

LOCALE_DIR = Path(__file__).resolve().parent / "locale"
DOMAIN = "messages"
# The language the templates and scripts are written in: it needs no catalog.
SOURCE_LANGUAGE = "en"


def catalog_path(language: str) -> Path:
    return LOCALE_DIR / language / "LC_MESSAGES" / f"{DOMAIN}.po"


@cache
def available_languages() -> tuple[str, ...]:
    """The languages a study may use: English and every language with a catalog."""
    found = sorted(
        path.parent.parent.name for path in LOCALE_DIR.glob(f"*/LC_MESSAGES/{DOMAIN}.po")
    )
    return (SOURCE_LANGUAGE, *(language for language in found if language != SOURCE_LANGUAGE))


@cache
def translations(language: str) -> NullTranslations:
    """The compiled catalog of ``language`` (English: the msgids themselves).

    ValueError for a language without a catalog, or a catalog that cannot be used.
    """
    if language == SOURCE_LANGUAGE:
        return NullTranslations()
    if language not in available_languages():
        raise ValueError(f"no catalog for language {language!r} in {LOCALE_DIR}")
    return compile_catalog(catalog_path(language), language)


def compile_catalog(path: Path, language: str) -> Translations:
    """Read the ``.po`` file at ``path`` and compile it in memory.

    ValueError, naming the file and the message, for a file Babel cannot read or a
    translation whose placeholders differ from its msgid's (it would break the page that
    shows it: ``%(velocity)s`` misspelt cannot be filled in).
    """
    with path.open("rb") as source:
        try:
            catalog = read_po(source, locale=language, domain=DOMAIN, abort_invalid=True)
        except Exception as exc:  # Babel raises PoFileError or a ValueError of its own
            raise ValueError(f"{path}: not a readable message catalog: {exc}") from None
    for message, errors in catalog.check():
        raise ValueError(f"{path}: the translation of {message.id!r}: {errors[0]}")
    compiled = io.BytesIO()
    write_mo(compiled, catalog, use_fuzzy=False)
    compiled.seek(0)
    return Translations(compiled, domain=DOMAIN)


def html_language(language: str) -> str:
    """The BCP 47 tag of a catalog's language, for ``<html lang>`` and the browser's Intl:
    ``pt_BR`` -> ``pt-BR``."""
    return language.replace("_", "-")


def _browser_preferences(accept_language: str) -> list[str]:
    """The languages of an Accept-Language header, most wanted first (``q=0``: refused)."""
    weighted: list[tuple[float, int, str]] = []
    for position, item in enumerate(accept_language.split(",")):
        tag, _, parameters = item.strip().partition(";")
        quality = 1.0
        name, _, value = parameters.strip().partition("=")
        if name.strip().lower() == "q":
            try:
                quality = float(value)
            except ValueError:
                continue
        if tag and tag != "*" and quality > 0:
            weighted.append((-quality, position, tag.replace("-", "_")))
    return [tag for _, _, tag in sorted(weighted)]


def negotiate_language(accept_language: str | None, offered: Sequence[str], fallback: str) -> str:
    """The language of ``offered`` the browser wants most, else ``fallback``.

    Tags compare without case; a regional preference matches its language (``de-AT``
    finds ``de``) when the region itself is not offered.
    """
    if not accept_language or not offered:
        return fallback
    by_tag = {language.lower(): language for language in offered}
    for wanted in _browser_preferences(accept_language):
        tag = wanted.lower()
        match = by_tag.get(tag) or by_tag.get(tag.split("_")[0])
        if match is not None:
            return match
    return fallback


def decimal_formatter(language: str) -> Callable[[float, int], str]:
    """A Jinja filter ``value|decimal(digits)``: the number as ``language`` writes it,
    with exactly ``digits`` decimals (``-5,0`` in German, ``-5.0`` in English)."""
    locale = locale_of(language)

    def decimal(value: float, digits: int = 0) -> str:
        pattern = "0." + "0" * digits if digits > 0 else "0"
        return format_decimal(value, format=pattern, locale=locale)

    return decimal


def locale_of(language: str) -> Locale:
    """Babel's locale of a catalog's language (ValueError if Babel knows no such locale)."""
    try:
        return Locale.parse(language)
    except (UnknownLocaleError, ValueError) as exc:
        raise ValueError(f"Babel knows no locale {language!r}: {exc}") from None


def numbers_formatter(language: str) -> Callable[[Sequence[int]], str]:
    """A Jinja filter ``numbers|numbers``: whole numbers as a list in ``language``'s words
    (``1, 2 and 4``; ``1, 2 und 4``)."""
    locale = locale_of(language)

    def numbers(values: Sequence[int]) -> str:
        return format_list([str(value) for value in values], locale=locale)

    return numbers
