"""Outputs users can trust (issue 17, items 1-4): one run per output folder, no stale outputs,
files complete or named partial, output paths checked before the work, no ignored flags."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from raptor.cli import main
from raptor.errors import InputError
from raptor.io import read_poses
from raptor.pipeline.outdir import LOCK_NAME, RunDirectory, partial_name
from raptor.sim import SimConfig, write_simulated_sequence


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("outputs") / "seq"
    write_simulated_sequence(SimConfig(scenario="tabletop", seed=2, frames=40), out)
    return out


@pytest.fixture(scope="module")
def long_seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("outputs") / "long"
    write_simulated_sequence(SimConfig(scenario="drone", seed=3, frames=4000), out)
    return out


def _track(seq: Path, out: Path, *extra: str) -> int:
    return main(["track", str(seq), "--out", str(out), "--no-eval", *extra])


# ---------------------------------------------------------------- 1. one run per folder


def test_partial_names_keep_the_suffix() -> None:
    assert partial_name("poses.csv") == "poses.partial.csv"
    assert partial_name("overlay.mp4") == "overlay.partial.mp4"
    assert partial_name("tum") == "tum.partial"


def test_a_second_run_on_a_locked_folder_fails_at_once(tmp_path: Path, seq: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    with RunDirectory(out):
        with pytest.raises(InputError, match="another raptor run is writing"):
            RunDirectory(out).open()
        assert _track(seq, out) == 2
    err = capsys.readouterr().err
    assert "another raptor run is writing to this folder" in err and "Traceback" not in err
    assert not (out / "poses.csv").exists()
    assert _track(seq, out) == 0  # the lock is released with the first run
    assert not (out / LOCK_NAME).exists()


def test_concurrent_cli_runs_one_wins_and_poses_stay_readable(tmp_path: Path,
                                                               long_seq: Path) -> None:
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "raptor", "track", str(long_seq), "--out", str(out),
           "--no-eval"]
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _wait_for(out / "poses.partial.csv", first)
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert second.returncode == 2 and "another raptor run" in second.stderr
    assert first.wait(timeout=300) == 0
    poses = read_poses(out / "poses.csv")
    assert len(poses.frame) > 0


def _wait_for(path: Path, proc: subprocess.Popen[bytes], timeout: float = 120.0,
              lines: int = 1) -> None:
    """Wait until ``path`` exists with at least ``lines`` lines (the run is writing it)."""
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.read_bytes().count(b"\n") >= lines):
        assert proc.poll() is None, f"the run ended before writing {path}"
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


# ---------------------------------------------------------------- 2. stale and partial outputs


def test_earlier_outputs_are_refused_without_overwrite(tmp_path: Path, seq: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert _track(seq, out) == 0
    (out / "metrics.json").write_text("{}")  # an earlier run's report
    assert _track(seq, out) == 2
    assert "pass --overwrite" in capsys.readouterr().err
    assert _track(seq, out, "--overwrite") == 0
    assert not (out / "metrics.json").exists()  # removed, not mixed with the new outputs
    assert sorted(p.name for p in out.iterdir()) == ["poses.csv", "tum"]


def test_a_killed_run_leaves_only_partial_names(tmp_path: Path, long_seq: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "raptor", "track", str(long_seq), "--out",
                             str(out), "--no-eval"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    _wait_for(out / "poses.partial.csv", proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    names = {p.name for p in out.iterdir()}
    assert "poses.csv" not in names and "tum" not in names
    assert "poses.partial.csv" in names
    read_poses(out / "poses.partial.csv")  # readable line by line as it streamed


def test_sigterm_finishes_poses_and_tum(tmp_path: Path, long_seq: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "raptor", "track", str(long_seq), "--out",
                             str(out), "--no-eval"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _wait_for(out / "poses.partial.csv", proc, lines=50)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert b"interrupted after" in err
    names = {p.name for p in out.iterdir()}
    assert names == {"poses.csv", "tum"}, names
    poses = read_poses(out / "poses.csv")
    n_frames = len(set(poses.frame.tolist()))
    assert 0 < n_frames < 4000
    assert any((out / "tum").iterdir())


# ---------------------------------------------------------------- 3. output paths


def test_out_naming_a_file_is_a_one_line_error(tmp_path: Path, seq: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert _track(seq, f) == 2
    err = capsys.readouterr().err
    assert "names a file, not a folder" in err and "Traceback" not in err


def test_out_that_cannot_be_created_is_a_one_line_error(seq: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert _track(seq, Path("/proc/raptor-no-such/out")) == 2
    err = capsys.readouterr().err
    assert "cannot write to the output folder" in err and "Traceback" not in err


def test_bag_out_is_checked_before_the_run(tmp_path: Path, seq: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("rosbags")
    bag = tmp_path / "poses.bag"
    bag.write_text("an earlier bag")
    out = tmp_path / "out"
    assert _track(seq, out, "--bag-out", str(bag)) == 2
    assert "--bag-out exists" in capsys.readouterr().err
    assert not out.exists()  # nothing was written before the refusal
    assert _track(seq, out, "--bag-out", "/proc/raptor-no-such/poses.bag") == 2
    assert "--bag-out: cannot create its folder" in capsys.readouterr().err
    assert not out.exists()


# ---------------------------------------------------------------- 4. flags


@pytest.mark.parametrize("flag", [["--tracker", "flow"], ["--redetect", "2"], ["--protocol"],
                                  ["--camera", "x.yaml"], ["--fps", "30"], ["--show"]])
def test_image_loop_flags_in_boxes_mode_are_errors(tmp_path: Path, seq: Path, flag: list[str],
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert _track(seq, tmp_path / "out", *flag) == 2
    err = capsys.readouterr().err
    assert f"{flag[0]} only apply to the image loop, and this run tracks recorded boxes" in err
    assert not (tmp_path / "out").exists()


def test_bag_out_is_honoured_in_boxes_mode(tmp_path: Path, seq: Path) -> None:
    pytest.importorskip("rosbags")
    from raptor.pipeline.rosbag import list_topics

    bag = tmp_path / "poses.bag"
    assert _track(seq, tmp_path / "out", "--bag-out", str(bag)) == 0
    assert bag.is_file() and list_topics(bag)


def test_video_in_boxes_mode_needs_images(tmp_path: Path, seq: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert _track(seq, tmp_path / "out", "--video", str(tmp_path / "o.mp4")) == 2
    assert "has no images/" in capsys.readouterr().err


def test_video_is_honoured_in_boxes_mode(tmp_path: Path) -> None:
    pytest.importorskip("pyrender")
    from raptor.sim.render import write_rendered_sequence

    rendered = tmp_path / "rendered"
    write_rendered_sequence(SimConfig(scenario="tabletop", seed=4, frames=12, width=160,
                                      height=120), rendered)
    assert main(["measure", str(rendered), "--out", str(rendered / "boxes.csv")]) == 0
    video = tmp_path / "out" / "overlay.mp4"
    assert _track(rendered, tmp_path / "out", "--video", str(video)) == 0
    assert video.is_file() and video.stat().st_size > 0
    import cv2

    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12


def test_input_flags_the_input_does_not_use_are_errors(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("pyrender")
    from raptor.sim.render import write_rendered_sequence

    rendered = tmp_path / "rendered"
    write_rendered_sequence(SimConfig(scenario="tabletop", seed=4, frames=3, width=160,
                                      height=120), rendered)
    cam = rendered / "camera.yaml"
    assert _track(rendered, tmp_path / "o1", "--camera", str(cam)) == 2
    assert "the sequence has its own camera.yaml" in capsys.readouterr().err
    assert _track(rendered, tmp_path / "o2", "--fps", "30") == 2
    assert "frames.csv has the timing" in capsys.readouterr().err
    import cv2

    video = tmp_path / "v.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (160, 120))
    for p in sorted((rendered / "images").iterdir()):
        writer.write(cv2.imread(str(p)))
    writer.release()
    assert main(["track", str(video), "--out", str(tmp_path / "o3"), "--camera", str(cam),
                 "--image-topic", "/cam/image"]) == 2
    assert "--image-topic only apply to bags, and the input is a video" in \
        capsys.readouterr().err
    assert not any((tmp_path / n).exists() for n in ("o1", "o2", "o3"))


def test_boxes_flag_in_image_mode_is_an_error(tmp_path: Path, seq: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", str(seq), "--out", str(tmp_path / "o"), "--front-end", "images",
                 "--boxes", str(seq / "boxes.csv")]) == 2
    assert "--boxes applies to boxes mode" in capsys.readouterr().err


def test_errors_found_before_the_run_write_nothing(tmp_path: Path, seq: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert _track(seq, out, "--dynamics", "no-such-model") == 2
    assert "unknown dynamics" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(("flags", "message"), [
    (["--gate-prob", "2"], "--gate-prob: gate.probability must be in (0, 1)"),
    (["--lost-after", "0"], "--lost-after: lost_after_s must be > 0 seconds"),
    (["--front-end", "images", "--redetect", "0"], "--redetect: redetect_period_s must be > 0"),
    (["--front-end", "images", "--min-score", "1.5"], "--min-score: tracker_min_score must be"),
    (["--front-end", "images", "--max-per-class", "0"], "--max-per-class: max_tracks_per_class"),
])
def test_bad_option_values_name_the_option(tmp_path: Path, seq: Path, flags: list[str],
                                           message: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert _track(seq, tmp_path / "out", *flags) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
