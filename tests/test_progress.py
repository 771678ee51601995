"""Progress of a long step: a bar on a terminal, a plain line at most once an interval in a log."""

import time

from tqdm.auto import tqdm

from pipeline.common import progress


def test_in_a_log_a_long_step_writes_a_line_at_most_once_an_interval(caplog, monkeypatch):
    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.2)
    monkeypatch.setattr(progress, "_is_terminal", lambda: False)
    with caplog.at_level("INFO", logger="pipeline.common.progress"):
        bar = progress.progress(total=10, desc="train exact", unit="it")
        for i in range(10):
            time.sleep(0.06)
            bar.set_postfix(loss=f"{i:.4f}")   # what a fit does every step: no line of its own
            bar.update(1)
        bar.close()
    lines = [r.getMessage() for r in caplog.records if r.name == "pipeline.common.progress"]
    assert 1 <= len(lines) <= 4, lines          # 0.6 s of work, at most one line per 0.2 s
    assert all("\n" not in line and "\r" not in line for line in lines)
    assert lines[0].startswith("train exact: ") and "/10 it (" in lines[0] and "s elapsed" in lines[0]
    assert "s left" in lines[0]


def test_on_a_terminal_it_is_a_bar_and_quiet_turns_it_off(monkeypatch, caplog):
    monkeypatch.setattr(progress, "_is_terminal", lambda: True)
    bar = progress.progress(total=3, desc="x")
    assert isinstance(bar, tqdm) and not isinstance(bar, progress.LogLines)
    bar.close()
    monkeypatch.setattr(progress, "ENABLED", False)
    monkeypatch.setattr(progress, "_is_terminal", lambda: False)
    with caplog.at_level("INFO", logger="pipeline.common.progress"):
        bar = progress.progress(total=3, desc="x")
        for _ in range(3):
            bar.update(1)
        bar.close()
    assert bar.disable and not caplog.records
