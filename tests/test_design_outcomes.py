"""The study file's [completion] and [instruction_video] tables: their errors name key and line."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from app.design import DesignError, default_design, load_design, parse_design

MEDIA = Path(__file__).resolve().parent / "media"


def _line_of(text: str, needle: str) -> int:
    return next(n for n, line in enumerate(text.splitlines(), start=1) if needle in line)


def test_each_outcome_is_a_code_put_into_prolifics_link_or_a_whole_url() -> None:
    design = parse_design(
        'sigma = 0.1\n\n[completion]\ncompleted = {code = "I2PWSFRG"}\n'
        'declined = "https://recruiter.example/no-consent"\n'
    )
    assert design.outcome_link("completed", "own-code") == (
        "https://app.prolific.com/submissions/complete?cc=I2PWSFRG"
    )
    assert design.outcome_link("declined") == "https://recruiter.example/no-consent"
    assert design.outcome_link("closed", "own-code") is None
    assert default_design().outcome_link("declined") is None


def test_a_code_goes_into_the_studys_own_recruiter_url() -> None:
    design = parse_design(
        '[completion]\nurl = "https://panel.example/finish?status={code}&id={completion_code}"\n'
        'completed = {code = "DONE-1"}\nclosed = {code = "LATE-1"}\n'
    )
    assert design.outcome_link("completed", "c0de") == (
        "https://panel.example/finish?status=DONE-1&id=c0de"
    )
    assert design.outcome_link("closed", "c0de") == (
        "https://panel.example/finish?status=LATE-1&id=c0de"
    )


@pytest.mark.parametrize(
    ("text", "key", "line_needle", "reason"),
    [
        (
            'sigma = 0.1\n[completion]\ncompleted = "ftp://recruiter.example/done"\n',
            "completion.completed",
            "ftp://",
            "http:// or https:// URL",
        ),
        (
            '[completion]\nclosed = {code = "I2 PW"}\n',
            "completion.closed",
            "I2 PW",
            "4 to 64 letters, digits",
        ),
        (
            '[completion]\ndeclined = {cc = "I2PWSFRG"}\n',
            "completion.declined",
            "cc =",
            "a code is written",
        ),
        (
            '[completion]\ndeclined = "https://recruiter.example/?id={completion_code}"\n',
            "completion.declined",
            "declined =",
            "declines consent has no {completion_code}",
        ),
        (
            '[completion]\nurl = "https://recruiter.example/done"\ncompleted = {code = "ABCD"}\n',
            "completion.url",
            "url =",
            "with {code}",
        ),
        (
            'completion_url = "https://a.example/"\n\n[completion]\n'
            'completed = "https://b.example/"\n',
            "completion.completed",
            "b.example",
            "either completion_url or [completion] completed",
        ),
        (
            'completion_url = "www.recruiter.example/done"\n',
            "completion_url",
            "completion_url",
            "should match pattern",
        ),
    ],
)
def test_a_bad_completion_link_is_refused_with_key_and_line(
    text: str, key: str, line_needle: str, reason: str
) -> None:
    with pytest.raises(DesignError) as raised:
        parse_design(text, source="lab.toml")
    message = str(raised.value)
    assert message.startswith(f"lab.toml, line {_line_of(text, line_needle)}: {key}: "), message
    assert reason in message


@pytest.fixture
def study_folder(tmp_path: Path) -> Path:
    shutil.copy(MEDIA / "instructions.webm", tmp_path / "intro.webm")
    shutil.copy(MEDIA / "instructions.vtt", tmp_path / "intro.vtt")
    (tmp_path / "notes.txt").write_text("not captions\n", encoding="utf-8")
    return tmp_path


def test_the_video_is_found_beside_the_study_file(study_folder: Path) -> None:
    study_file = study_folder / "study.toml"
    study_file.write_text(
        '[instruction_video]\nfile = "intro.webm"\ncaptions = "intro.vtt"\n', encoding="utf-8"
    )
    video = load_design(study_file).instruction_video
    assert video is not None
    assert video.file == study_folder / "intro.webm" and video.media_type == "video/webm"
    assert video.captions == study_folder / "intro.vtt"
    assert (video.captions_language, video.captions_label) == ("en", "English")
    assert default_design().instruction_video is None


@pytest.mark.parametrize(
    ("table", "key", "line_needle", "reason"),
    [
        ('file = "absent.webm"\ncaptions = "intro.vtt"\n', "file", "absent", "is not a file"),
        ('file = "notes.txt"\ncaptions = "intro.vtt"\n', "file", "notes", "MP4 or WebM"),
        ('file = "intro.webm"\ncaptions = "notes.txt"\n', "captions", "notes", "WebVTT"),
        ('file = "intro.webm"\ncaptions = "gone.vtt"\n', "captions", "gone", "is not a file"),
        ('file = "intro.webm"\n', "captions", "[instruction_video]", "Field required"),
        (
            'file = "intro.webm"\ncaptions = "intro.vtt"\ncaptions_language = "English"\n',
            "captions_language",
            "captions_language",
            "should match pattern",
        ),
    ],
)
def test_a_bad_video_is_refused_at_load_with_key_and_line(
    study_folder: Path, table: str, key: str, line_needle: str, reason: str
) -> None:
    text = "sigma = 0.1\n\n[instruction_video]\n" + table
    study_file = study_folder / "study.toml"
    study_file.write_text(text, encoding="utf-8")
    with pytest.raises(DesignError) as raised:
        load_design(study_file)
    message = str(raised.value)
    line = _line_of(text, line_needle)
    assert message.startswith(f"{study_file}, line {line}: instruction_video.{key}: "), message
    assert reason in message


SESSIONS = (
    '[[phases]]\nskill = "S1"\n\n[[phases]]\nskill = "S2"\n\n[[phases]]\nskill = "S1"\n\n'
    "[[sessions]]\nphases = [2]\nafter_days = 7\nwindow_days = 7\n\n"
    "[[sessions]]\nphases = [3]\nafter_days = 7\nwindow_days = 7\n\n"
)


def test_each_session_before_the_last_may_end_with_a_recruiters_code_of_its_own() -> None:
    design = parse_design(
        SESSIONS + '[completion]\ncompleted = {code = "DONE2027"}\n\n'
        '[completion.sessions]\n1 = {code = "P1DONE01"}\n2 = "https://panel.example/part-2"\n'
    )
    first, second = design.session_end(1), design.session_end(2)
    assert first is not None and second is not None
    assert first.code == "P1DONE01"
    assert first.link == "https://app.prolific.com/submissions/complete?cc=P1DONE01"
    assert (second.code, second.link) == (None, "https://panel.example/part-2")
    assert design.session_end(3) is None  # the last session's end is completed
    assert default_design().session_end(1) is None


@pytest.mark.parametrize(
    ("text", "line_needle", "reason"),
    [
        (
            SESSIONS + '[completion.sessions]\n3 = {code = "P3DONE01"}\n',
            "3 = ",
            r"completion.sessions.3: must name a session that another follows \(1..2\)",
        ),
        (
            SESSIONS + '[completion.sessions]\n1 = "https://panel.example/?c={completion_code}"\n',
            "1 = ",
            "completion.sessions.1: the end of a session gives no {completion_code}",
        ),
        (
            'sigma = 0.1\n\n[completion.sessions]\n1 = {code = "P1DONE01"}\n',
            "1 = ",
            "completion.sessions.1: the study runs in one sitting",
        ),
    ],
)
def test_a_wrong_session_outcome_is_refused_with_its_key_and_line(
    text: str, line_needle: str, reason: str
) -> None:
    with pytest.raises(DesignError, match=f"line {_line_of(text, line_needle)}: {reason}"):
        parse_design(text)
