"""``slungload animate`` and ``run --animate``: the GIF/MP4 a user opens, checked for what
must be true of it (frame count = duration x fps / speed, frame size, frames that are not
blank and differ), and bad input refused in one line with nothing written."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from slungload.analysis import animation
from slungload.analysis.animation import (
    frame_count,
    frame_indices,
    load_recordings,
    recording_from_series,
    render_animation,
)
from slungload.cli import main
from slungload.sim.scenario import load_scenario

DURATION_S = 6.0


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A Case 2 results directory, 6 s, with and without payload control."""
    out = tmp_path_factory.mktemp("anim") / "case2"
    assert main(["run", "case2", "--duration", str(DURATION_S), "--pc", "both",
                 "--out", str(out), "--json"]) == 0  # fmt: skip
    return out


def _frames(path):
    with Image.open(path) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=int))
        return frames


def _not_blank(frame: np.ndarray) -> bool:
    """Some tenth of the pixels are not the background, and there are many colours."""
    background = frame[0, 0]
    drawn = np.any(frame != background, axis=-1).mean()
    colours = len(np.unique(frame.reshape(-1, 3), axis=0))
    return drawn > 0.1 and colours > 20


def test_frames_are_decimated_in_real_time_scaled_time():
    t = np.arange(6000) * 0.01  # 60 s at 100 Hz
    assert frame_count(60.0, 10, 1.0) == 600
    idx = frame_indices(t, 10, 1.0)
    assert len(idx) == 600 and idx[1] == 10 and idx[-1] == 5990
    idx = frame_indices(t, 25, 2.0)  # 2x real time: 60 s in 30 s of video
    assert len(idx) == 750 and idx[1] == 8 and np.all(np.diff(idx) >= 7)
    assert len(frame_indices(t, 1, 100.0)) == 1


def test_animate_gif_has_the_frames_the_size_and_pixels(results, tmp_path, capsys):
    out = tmp_path / "on.gif"
    assert main(["animate", str(results), "--pc", "on", "--out", str(out), "--fps", "10",
                 "--speed", "1.5", "--json"]) == 0  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    expected = round(DURATION_S * 10 / 1.5)
    assert report["frames"] == expected and report["out"] == str(out)
    assert report["render_s"] > 0 and report["runs"] == ["on"]
    frames = _frames(out)
    assert len(frames) == expected
    assert frames[0].shape == (450, 800, 3)
    assert all(_not_blank(frames[k]) for k in (0, expected // 2, expected - 1))
    changed = np.any(frames[0] != frames[-1], axis=-1).sum()
    assert changed > 100  # the cursor, the clock and the vehicles moved
    with Image.open(out) as im:
        assert im.info["duration"] == 100  # ms per frame at 10 frames/s


def test_animate_both_side_by_side_into_the_results_directory(results, capsys):
    assert main(["animate", str(results), "--fps", "5", "--speed", "2"]) == 0
    line = capsys.readouterr().out
    out = results / "animation-pc-both.gif"
    assert str(out) in line and "15 frames" in line
    frames = _frames(out)
    assert len(frames) == 15 and frames[0].shape == (720, 1024, 3)
    left, right = frames[-1][:, :512], frames[-1][:, 512:]
    assert _not_blank(left) and _not_blank(right)
    # an existing file is kept unless --overwrite
    assert main(["animate", str(results), "--fps", "5", "--speed", "2"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["animate", str(results), "--fps", "5", "--speed", "4", "--overwrite"]) == 0


def test_run_animate_writes_the_animation_with_the_results(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "case2", "--duration", "5", "--out", str(out), "--animate",
                 "--json"]) == 0  # fmt: skip
    frames = _frames(out / "animation.gif")
    assert len(frames) == 50 and _not_blank(frames[-1])


def test_slack_cable_is_dashed_and_tension_sets_its_colour(tmp_path):
    n = 50
    t = np.arange(n) * 0.01
    r1 = np.tile([0.0, 5.0, -20.0], (n, 1))
    r2 = np.tile([0.0, -5.0, -20.0], (n, 1))
    series = {"t_s": t, "r1_ned_m": r1, "r2_ned_m": r2, "eta_1_rad": np.zeros((n, 3)),
              "eta_2_rad": np.zeros((n, 3)), "r_payload_ned_m": np.tile([0, 0, -8.0], (n, 1)),
              "r_ref_ned_m": np.tile([0, 0, -20.0], (n, 1)),
              "tension_n": np.column_stack([np.full(n, 500.0), np.zeros(n)]),
              "zeta_rad": np.zeros(n), "zeta_hat_rad": np.full(n, np.nan)}  # fmt: skip
    rec = recording_from_series("on", series, load_scenario("case2"))
    fig, (scene,) = animation._figure([rec])
    scene.update(10)
    taut, slack = scene.cables
    assert taut.get_linestyle() == "-" and slack.get_linestyle() == "--"
    assert taut.get_color() != slack.get_color()
    result = render_animation([rec], tmp_path / "slack.gif", fps=50, speed=1.0)
    assert result.frames == 25 and len(_frames(tmp_path / "slack.gif")) == 25


def test_an_old_results_directory_without_the_fields_is_refused(results, tmp_path):
    with np.load(results / "series-pc-on.npz") as npz:
        series = {k: npz[k] for k in npz.files if k != "r_payload_ned_m"}
    with pytest.raises(ValueError, match="r_payload_ned_m missing"):
        recording_from_series("on", series, load_scenario("case2"))


@pytest.mark.parametrize("argv, needle", [
    (["animate", "{tmp}"], "not a results directory"),
    (["animate", "{tmp}/nope"], "not a directory"),
    (["animate", "{res}", "--out", "{tmp}/a.avi"], "unknown format '.avi'"),
    (["animate", "{res}", "--out", "{tmp}/a"], "unknown format ''"),
    (["animate", "{res}", "--fps", "0", "--out", "{tmp}/a.gif"], "--fps = 0"),
    (["animate", "{res}", "--fps", "61", "--out", "{tmp}/a.gif"], "[1, 60]"),
    (["animate", "{res}", "--speed", "inf", "--out", "{tmp}/a.gif"], "--speed = inf"),
    (["animate", "{res}", "--out", "{tmp}/missing/a.gif"], "not an existing directory"),
    (["run", "case2", "--animate", "x.gif"], "needs --out"),
    (["run", "case2", "--out", "{tmp}/r", "--animate", "d/x.gif"], "without a directory"),
    (["run", "case2", "--out", "{tmp}/r", "--animate", "x.png"], "unknown format '.png'"),
])  # fmt: skip
def test_bad_input_is_one_line_exit_2_nothing_written(results, tmp_path, capsys, argv,
                                                      needle):  # fmt: skip
    args = [a.format(tmp=tmp_path, res=results) for a in argv]
    before = sorted(results.iterdir())
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == [] and sorted(results.iterdir()) == before


def test_mp4_without_ffmpeg_is_one_line_exit_2(results, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(animation, "find_ffmpeg", lambda: None)
    assert main(["animate", str(results), "--out", str(tmp_path / "a.mp4")]) == 2
    err = capsys.readouterr().err
    assert "MP4 needs ffmpeg" in err and len(err.strip().splitlines()) == 1
    assert main(["run", "case2", "--out", str(tmp_path / "r"), "--animate", "a.mp4"]) == 2
    assert "MP4 needs ffmpeg" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_mp4_through_ffmpeg(results, tmp_path, capsys):
    ffmpeg = animation.find_ffmpeg()
    if ffmpeg is None:
        pytest.skip("no ffmpeg on the PATH and no imageio-ffmpeg")
    out = tmp_path / "both.mp4"
    assert main(["animate", str(results), "--out", str(out), "--fps", "10", "--json"]) == 0
    frames = json.loads(capsys.readouterr().out)["frames"]
    assert frames == 60
    probe = subprocess.run([ffmpeg, "-i", str(out), "-map", "0:v:0", "-c", "copy", "-f",
                            "null", "-"], capture_output=True, text=True)  # fmt: skip
    counted = re.findall(r"frame=\s*(\d+)", probe.stderr)
    assert counted and int(counted[-1]) == frames


def test_recordings_of_a_directory(results, tmp_path):
    recs = load_recordings(results)
    assert [r.key for r in recs] == ["off", "on"]
    assert recs[0].duration_s == pytest.approx(DURATION_S)
    only_on = tmp_path / "only-on"
    shutil.copytree(results, only_on)
    (only_on / "series-pc-off.npz").unlink()
    assert [r.key for r in load_recordings(only_on)] == ["on"]
    with pytest.raises(ValueError, match="holds no run with payload control off"):
        load_recordings(only_on, "off")
    with pytest.raises(ValueError, match="--pc both needs runs with and without"):
        load_recordings(only_on, "both")


def test_rendering_uses_no_pyplot_and_sets_no_backend(results, tmp_path):
    code = ("import sys; "
            "from slungload.analysis.animation import load_recordings, render_animation; "
            f"render_animation(load_recordings({str(results)!r}, 'on'), "
            f"{str(tmp_path / 'x.gif')!r}, fps=2); "
            "print('matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    assert out.split() == ["False"]
    source = animation.__file__
    with open(source, encoding="utf-8") as f:
        assert "matplotlib.use(" not in f.read()
