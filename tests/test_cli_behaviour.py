"""``musv run`` around its results: a reader that leaves early, -q/-v, progress in a log, a reused folder."""

from __future__ import annotations

import io
import subprocess
import sys

import pytest

from musv.cli import BROKEN_PIPE, Stdout, main
from musv.cli.run import Progress, duration


@pytest.fixture
def short(paper_dir, tmp_path):
    """Condition 2 cut to 30 s of simulated time (a run that ends at its time limit, exit 3)."""
    text = (paper_dir / "condition2.toml").read_text(encoding="utf-8")
    assert "max_time_s = 20000.0" in text
    path = tmp_path / "short.toml"
    path.write_text(text.replace("max_time_s = 20000.0", "max_time_s = 30.0", 1), encoding="utf-8")
    return path


class _Closing(io.StringIO):
    """A standard output whose reader leaves after ``lines`` lines (as ``| head -n lines``)."""

    def __init__(self, lines: int) -> None:
        super().__init__()
        self.left = lines

    def write(self, text: str) -> int:
        if self.left <= 0:
            raise BrokenPipeError(32, "Broken pipe")
        self.left -= text.count("\n")
        return super().write(text)


def test_stdout_drops_lines_once_its_reader_has_gone(monkeypatch):
    fake = _Closing(lines=1)
    monkeypatch.setattr(sys, "stdout", fake)
    say = Stdout()
    say("first")
    say("second")  # the reader has gone: dropped, no exception
    say("third")
    assert fake.getvalue() == "first\n" and say.broken
    assert say.status(0) == BROKEN_PIPE and say.status(3) == BROKEN_PIPE
    assert say.status(130) == 130  # an interruption says more than a lost line


def test_quiet_prints_nothing(monkeypatch):
    fake = io.StringIO()
    monkeypatch.setattr(sys, "stdout", fake)
    say = Stdout(quiet=True)
    say("anything")
    assert fake.getvalue() == "" and say.status(0) == 0


def test_a_run_whose_reader_leaves_still_writes_its_folder(short, tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    monkeypatch.setattr(sys, "stdout", _Closing(lines=1))
    assert main(["run", str(short), "--out", str(out), "--no-animation"]) == BROKEN_PIPE
    err = capsys.readouterr().err
    assert "Traceback" not in err and "BrokenPipeError" not in err
    for name in ("log.npz", "log.csv", "metrics.json", "paths.png", "report.html"):
        assert (out / name).is_file(), name


def test_musv_run_into_head_ends_quietly_with_141(short, tmp_path):
    """A real pipe closed by its reader: no traceback, not even from the interpreter's last flush."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "musv", "run", str(short), "--out", str(out),
                             "--no-animation"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # as head -1 does
    err = proc.stderr.read().decode()
    status = proc.wait(timeout=600)
    assert first.strip(), "the first summary line reached the reader"
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    # 141 when the pipe was found closed; 3 if every line was written before the reader left.
    assert status in (BROKEN_PIPE, 3)
    assert (out / "metrics.json").is_file()


def test_quiet_run_prints_only_warnings(short, tmp_path, capsys):
    assert main(["run", str(short), "--out", str(tmp_path / "run"), "--no-animation", "-q"]) == 3
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "time limit (30 s) before every vessel arrived" in captured.err
    assert "progress" not in captured.err


def test_verbose_run_times_each_figure(short, tmp_path, capsys):
    assert main(["run", str(short), "--out", str(tmp_path / "run"), "--no-animation", "-v"]) == 3
    out = capsys.readouterr().out
    assert "5 vessels, 1 obstacle, method ANSB" in out and "steps of" in out
    for stem in ("paths", "speed-usv1", "speeds", "formation-error", "distances"):
        assert f"  figure {stem}" in out, stem


def test_quiet_and_verbose_together_are_refused(short, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", str(short), "-q", "-v"])
    assert stop.value.code == 2 and "not allowed with" in capsys.readouterr().err


def test_a_reused_folder_keeps_no_view_of_the_earlier_run(short, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("animation.gif", "animation.mp4", "log.parquet"):
        (out / name).write_bytes(b"from an earlier run")
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    assert main(["run", str(short), "--out", str(out), "--no-animation"]) == 3
    assert not (out / "animation.gif").exists() and not (out / "animation.mp4").exists()
    assert not (out / "log.parquet").exists()
    assert (out / "notes.txt").read_text(encoding="utf-8") == "mine"  # not a view: left alone
    said = capsys.readouterr().out
    assert "removed               animation.gif (of an earlier run" in said


def test_progress_without_a_terminal_writes_a_plain_line_now_and_then(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    clock = iter([0.0, 1.0, 12.0, 13.0, 30.0])
    monkeypatch.setattr("musv.cli.run.time.monotonic", lambda: next(clock))
    progress = Progress("run (ANSB)")  # started at wall time 0
    assert not progress.tty
    progress(10.0, 1000.0)  # 1 s of wall time: too soon
    progress(200.0, 1000.0)  # 12 s and 20 % since the start: a line
    progress(210.0, 1000.0)  # 1 s later and 1 %: too soon
    progress(500.0, 1000.0)  # 18 s later and 29 %: a line
    lines = err.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in err.getvalue()
    assert lines[0].startswith("musv: progress: run (ANSB): t = 200 s of max_time 1000 s (20%)")
    # 200 s simulated in 12 s of wall time: the 800 s left take at most 48 s more
    assert "after 12 s of wall time; at most ~48 s left" in lines[0]
    assert "after 30 s of wall time; at most ~30 s left" in lines[1]


def test_progress_on_a_terminal_shows_the_time_left():
    line = Progress("run").line(250.0, 1000.0, 100.0)
    assert "25%" in line and "1 min 40 s elapsed, at most ~5 min 00 s left" in line


@pytest.mark.parametrize(("seconds", "text"), [(0.4, "0 s"), (59.6, "1 min 00 s"),
                                               (125, "2 min 05 s"), (7620, "2 h 07 min")])
def test_duration_reads_as_a_person_would(seconds, text):
    assert duration(seconds) == text
