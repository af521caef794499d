"""The end-of-run summary: phrases wrap between each other, never inside one."""

from __future__ import annotations

import io

from rich.console import Console

from coopgrasp.analysis.summary import print_phrases

PHRASES = [
    "separation H: final 42.70 mm",
    "min 42.22 mm",
    "max while holding 42.94 mm",
    "W 50.0 mm",
]


def _printed(width: int, phrases: list[str]) -> list[str]:
    buf = io.StringIO()
    print_phrases(Console(file=buf, width=width, color_system=None), phrases)
    return buf.getvalue().splitlines()


def test_lines_break_between_phrases_at_80_columns() -> None:
    lines = _printed(80, PHRASES)
    assert lines == [
        "separation H: final 42.70 mm, min 42.22 mm, max while holding 42.94 mm,",
        "  W 50.0 mm",
    ]
    assert all(len(line) <= 80 for line in lines)


def test_a_wide_terminal_keeps_one_line_and_markup_is_not_counted() -> None:
    assert _printed(120, PHRASES) == [
        "separation H: final 42.70 mm, min 42.22 mm, max while holding 42.94 mm, W 50.0 mm"
    ]
    assert _printed(80, ["[green]held[/]: slip 0.00 mm", "object moved 2.84 mm"]) == [
        "held: slip 0.00 mm, object moved 2.84 mm"
    ]


def test_every_phrase_stays_whole_on_a_narrow_terminal() -> None:
    lines = _printed(40, PHRASES)
    assert len(lines) > 2
    pieces = [p for line in lines for p in line.strip().rstrip(",").split(", ")]
    assert pieces == PHRASES
