"""Progress bars (tqdm): drawn only on a terminal, never into redirected logs, off with -q."""

from __future__ import annotations

import io
import types
from pathlib import Path

import pytest

from raptor.cli import build_parser, main
from raptor.cli._common import progress


class _Tty(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def _boxes_sequence(tmp_path: Path, frames: int = 220) -> Path:
    seq = tmp_path / "seq"
    assert main(["simulate", "--frames", str(frames), "--seed", "3", "--out", str(seq)]) == 0
    return seq


def _track(seq: Path, out: Path, monkeypatch: pytest.MonkeyPatch, stderr: io.StringIO,
           *flags: str) -> str:
    monkeypatch.setattr("sys.stderr", stderr)
    assert main([*flags, "track", str(seq), "--out", str(out), "--no-eval"]) == 0
    return stderr.getvalue()


def test_progress_writes_nothing_to_a_redirected_stream(monkeypatch: pytest.MonkeyPatch) -> None:
    log = io.StringIO()  # a file or a pipe: not a terminal
    monkeypatch.setattr("sys.stderr", log)
    assert list(progress(range(500), 500, "track", min_total=1)) == list(range(500))
    assert log.getvalue() == ""
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert list(progress(range(500), 500, "track", min_total=1)) == list(range(500))
    text = tty.getvalue()
    assert "track" in text and "500/500" in text and "frame/s" in text
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert list(progress(iter(range(5)), 5, "x", min_total=1, enabled=False)) == list(range(5))
    assert list(progress(range(5), 5, "x", min_total=10)) == list(range(5))  # a short run
    assert tty.getvalue() == ""


def test_track_progress_only_on_a_terminal_and_not_with_quiet(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seq = _boxes_sequence(tmp_path)
    capsys.readouterr()
    on_tty = _track(seq, tmp_path / "a", monkeypatch, _Tty())
    assert "track" in on_tty and "220/220" in on_tty  # tqdm: count, rate, elapsed<remaining
    assert "<" in on_tty
    assert _track(seq, tmp_path / "b", monkeypatch, io.StringIO()) == ""  # a log: nothing
    assert _track(seq, tmp_path / "c", monkeypatch, _Tty(), "-q") == ""
    assert _track(seq, tmp_path / "d", monkeypatch, _Tty(), "--quiet") == ""
    poses = [(tmp_path / d / "poses.csv").read_bytes() for d in "abcd"]
    assert all(p == poses[0] for p in poses)


def test_quiet_before_or_after_the_subcommand() -> None:
    parser = build_parser()
    assert parser.parse_args(["-q", "classes"]).quiet is True
    assert parser.parse_args(["classes", "--quiet"]).quiet is True
    assert parser.parse_args(["classes"]).quiet is False


def test_simulate_render_progress_follows_quiet(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`raptor simulate --render` hands its renderer a progress wrapper that obeys -q."""
    import raptor.sim.render as render_mod

    def fake_render(sim_config: object, out: object, config: object, boxes: bool = False,
                    progress: object = None) -> object:
        assert callable(progress)
        assert list(progress(range(40), 40)) == list(range(40))
        return types.SimpleNamespace(frames=40, gt_rows=0, occluded_frames={})

    monkeypatch.setattr(render_mod, "write_rendered_sequence", fake_render)
    for flags, drawn in (((), True), (("-q",), False)):
        tty = _Tty()
        monkeypatch.setattr("sys.stderr", tty)
        assert main([*flags, "simulate", "--render", "--out", str(tmp_path / "r")]) == 0
        assert ("rendering" in tty.getvalue() and "40/40" in tty.getvalue()) is drawn
    log = io.StringIO()
    monkeypatch.setattr("sys.stderr", log)
    assert main(["simulate", "--render", "--out", str(tmp_path / "r")]) == 0
    assert log.getvalue() == ""
    capsys.readouterr()


def test_train_detector_batches_follow_the_terminal_and_quiet(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from raptor.cli.train_detector import BatchBars

    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    bars = BatchBars()
    for i in range(1, 9):
        bars.on_batch(i, 8, 0.5)
    bars.end_epoch()
    assert "\r" in tty.getvalue() and "batches" in tty.getvalue()
    quiet = _Tty()
    monkeypatch.setattr("sys.stderr", quiet)
    bars = BatchBars(enabled=False)
    for i in range(1, 9):
        bars.on_batch(i, 8, 0.5)
    bars.end_epoch()
    assert quiet.getvalue() == ""
    log = io.StringIO()
    monkeypatch.setattr("sys.stderr", log)
    bars = BatchBars()
    for i in range(1, 9):
        bars.on_batch(i, 8, 0.5)
    assert "\r" not in log.getvalue() and "batch 2/8 loss 0.500" in log.getvalue()


def test_boxes_mode_overlay_video_is_h264_and_named(
    tmp_path: Path, tiny_sequence, capsys: pytest.CaptureFixture[str]  # type: ignore[no-untyped-def]
) -> None:
    av = pytest.importorskip("av")
    seq = tiny_sequence(n_frames=6, images=True)
    video = tmp_path / "o.mp4"
    assert main(["track", str(seq), "--out", str(tmp_path / "out"), "--no-eval",
                 "--video", str(video)]) == 0
    assert f"wrote the overlay video {video} (H.264, libx264)" in capsys.readouterr().out
    with av.open(str(video)) as c:
        assert c.streams.video[0].codec_context.name == "h264"
        assert sum(1 for _ in c.decode(video=0)) == 6


def test_a_closed_stdout_pipe_ends_the_command_quietly(tmp_path: Path) -> None:
    # `raptor ... | head`: the reader goes away; the command exits 141 with no traceback
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "raptor", "simulate", "--scenario", "tabletop", "--frames",
           "5", "--out", str(tmp_path / "s")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # nobody reads: the first print raises BrokenPipeError
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipeError" not in err
