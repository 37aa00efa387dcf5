"""Animated [[render]] entries as plain data: keys, smooth interpolation, frames as pure
functions of (job, frame), --frames/--shard selections; and what animated renders show."""

from __future__ import annotations

import json

import numpy as np
import pytest

from label_volumes.addon.plan.animation import interpolate
from label_volumes.addon.plan.frames import (
    batch_frames,
    frame_of,
    parse_frame_range,
    parse_shard,
    select_frames,
    settings_hash,
)
from label_volumes.addon.plan.values import job_from_values
from label_volumes.convert.errors import ArgumentError

from helpers import COLORS, SAMPLE, read_png, run

#: A clip plane sweeping through the sample along x in 6 frames (32 px, draft).
SWEEP = {
    "source": SAMPLE, "colors": COLORS, "size": [32, 32], "preset": "draft",
    "output": "sweep_{frame:02d}.png", "frames": 6,
    "clip_plane_path": [
        {"frame": 0, "plane": [-50, 0, 0, 1, 0, 0]}, {"frame": 5, "plane": [5, 0, 0, 1, 0, 0]},
    ],
}  # fmt: skip


def job(tmp_path, **values):
    """A checked job of the sample from option values (relative to ``tmp_path``)."""
    return job_from_values({"source": SAMPLE, "colors": COLORS, **values}, tmp_path, "test")


def test_interpolation_is_smooth_through_the_keys_and_holds_at_the_ends():
    frames, values = [0, 4, 10], [[0.0], [4.0], [0.0]]
    curve = [float(interpolate(frames, values, t)[0]) for t in np.arange(-2, 12.01, 0.25)]
    at = dict(zip(np.arange(-2, 12.01, 0.25).tolist(), curve, strict=True))
    assert (at[0.0], at[4.0], at[10.0]) == (0.0, 4.0, 0.0)  # through every key
    assert at[-2.0] == 0.0 and at[12.0] == 0.0  # held before the first and after the last
    steps = np.diff(curve)
    assert np.abs(np.diff(steps)).max() < 0.1  # no kinks: the slope changes gradually
    two = [float(interpolate([0, 10], [[0.0], [1.0]], t)[0]) for t in (0, 1, 5, 9, 10)]
    assert two == pytest.approx([0.0, 0.028, 0.5, 0.972, 1.0])  # smoothstep: eases in and out


def test_frames_are_pure_functions_of_job_and_frame(tmp_path):
    sweep = job(tmp_path, **{k: v for k, v in SWEEP.items() if k not in ("source", "colors")})
    first = [frame_of(sweep, n) for n in range(6)]
    again = [frame_of(sweep, n) for n in (5, 2, 0, 4, 1, 3)]
    assert sorted(again, key=lambda f: f.frame) == first
    assert [f.job.clip_planes[-1][0] for f in first] == pytest.approx(
        [-50, -44.28, -30.64, -14.36, -0.72, 5], abs=0.01
    )
    assert [f.path.name for f in first] == [f"sweep_{n:02d}.png" for n in range(6)]
    assert len({settings_hash(f) for f in first}) == 6
    assert settings_hash(frame_of(sweep, 3)) == settings_hash(first[3])


def test_camera_path_structure_keys_and_turntable_frames(tmp_path):
    cams = [{"frame": 0, "position": [0, -300, 50], "focal_point": [-20, 50, 50]},
            {"frame": 8, "position": [300, 50, 50], "focal_point": [-20, 50, 50],
             "view_up": [0, 0, 1], "view_angle": 40}]  # fmt: skip
    keys = [{"structure": "left_*", "frame": 2, "opacity": 0.0},
            {"structure": "left_*", "frame": 6, "opacity": 0.5},
            {"structure": "17", "frame": 0, "visible": False},
            {"structure": "17", "frame": 4, "visible": True}]  # fmt: skip
    moving = job(tmp_path, output="m.png", camera_path=cams, structure_keys=keys)
    frames = [frame_of(moving, n).job for n in range(9)]  # 9 frames: one past the last key
    assert len(batch_frames([moving])) == 9
    assert frames[0].camera_position == (0, -300, 50) and frames[8].camera_view_angle == 40
    assert frames[4].camera_view_angle == pytest.approx(35)
    left = [f.structures[0] for f in frames]
    assert [s.alpha for s in left] == pytest.approx([0, 0, 0, 0.078125, 0.25, 0.421875, 0.5,
                                                     0.5, 0.5])  # fmt: skip
    assert [f.structures[1].visible for f in frames] == [False] * 4 + [True] * 5
    turn = batch_frames([job(tmp_path, output="t.png", turntable=4)])
    assert [f.orbit_deg for f in turn] == [0, 90, 180, 270]


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"frames": 3, "turntable": 4}, "turntable = 4 is one revolution in 4 frames; frames = 3 "
         "disagrees \\(give one of them\\)"),
        ({"frames": 3, "clip_box_path": [{"frame": 3, "box": [0, 1, 0, 1, 0, 1]}]},
         "clip_box_path has a key on frame 3, past the last frame 2"),
        ({"clip_plane_path": [{"frame": 0, "plane": [0, 0, 0, 1, 0, 0]},
                              {"frame": 2, "plane": [0, 0, 0, -1, 0, 0]}]},
         "clip_plane_path on frame 1: the normal is zero"),
        ({"clip_plane_path": [{"frame": 0, "plane": [0, 0, 0, 1, 0, 0]},
                              {"frame": 0, "plane": [0, 0, 0, 1, 0, 0]}]},
         "clip_plane_path has two keys on one frame"),
        ({"camera_path": [{"frame": 0, "position": [0, 0, 0]}]},
         r"camera_path\[0\]: a camera key needs a focal_point"),
        ({"camera_path": [{"frame": 0, "position": [0, 0, 9], "focal_point": [0, 0, 0]}]},
         r"camera_path on frame 0: the camera view up \(0, 0, 1\) is parallel to the view "
         r"direction \(0, 0, -1\): choose a view up across it$"),
        ({"camera_path": [{"frame": 0, "position": [0, 9, 0], "focal_point": [0, 0, 0]}],
          "view": "left"}, "camera_path moves the camera itself; it excludes turntable, view"),
        ({"structure_keys": [{"structure": "x", "frame": 0}]},
         r"structure_keys\[0\]: a structure key needs an opacity or visible"),
        ({"structure_keys": [{"structure": "x", "frame": 0, "opacity": 2}]},
         r"structure_keys\[0\]: opacity must be in 0..1, got 2"),
        ({"clip_box_path": {"frame": 0}}, "clip_box_path must be a list of tables"),
        ({"frames": 2, "movie": "m.mov"}, r"movie \S+m\.mov: the file must end in \.mp4"),
        ({"frames": 2, "movie": "m.mp4", "size": [33, 32]},
         "movie m.mp4: H.264 needs an even width and height, got 33x32"),
        ({"frames": 2, "fps": 0}, r"fps must be in \(0, 1000\], got 0.0"),
    ],
)  # fmt: skip
def test_bad_animation_values_are_refused_with_one_line(tmp_path, values, message):
    with pytest.raises(ArgumentError, match=f"^test: {message}"):
        job(tmp_path, output="a.png", **values)


def test_shards_are_disjoint_and_cover_every_image():
    for total in (1, 5, 6, 24, 97):
        for n in (1, 2, 3, 7, 100):
            shards = [select_frames(total, shard=(k, n)) for k in range(1, n + 1)]
            flat = [i for s in shards for i in s]
            assert sorted(flat) == list(range(total)) and len(flat) == total
            assert max(map(len, shards)) - min(map(len, shards)) <= 1
    assert select_frames(10, frames=(2, 7)) == [2, 3, 4, 5, 6, 7]
    assert select_frames(10, frames=(2, 7), shard=(2, 2)) == [5, 6, 7]
    assert select_frames(10, frames=(8, 30)) == [8, 9]
    assert (parse_frame_range("3-17"), parse_frame_range("4"), parse_shard("2/5")) == (
        (3, 17), (4, 4), (2, 5),
    )  # fmt: skip
    for text, message in (("3-1", "the last image comes before the first"), ("a", "expected")):
        with pytest.raises(ArgumentError, match=f"^--frames '{text}': {message}"):
            parse_frame_range(text)
    for text in ("0/2", "3/2", "1-2"):
        with pytest.raises(ArgumentError, match=rf"^--shard '{text}': expected K/N with 1 <= K"):
            parse_shard(text)
    with pytest.raises(ArgumentError, match=r"^--frames 10-12: the batch has images 0..9 only"):
        select_frames(10, frames=(10, 12))


@pytest.mark.render
def test_animated_frames_render_what_their_keys_say(tmp_path, capsys):
    """Frame 0 of a camera path is the still of its first camera; a structure faded to 0
    is gone; the sweep hides more of the atlas frame by frame; every image of the batch
    counts for --frames."""
    cam = {"position": [0, -300, 50], "focal_point": [-20, 50, 50], "view_up": [0, 0, 1]}
    turned = {"frame": 2, **cam, "position": [300, 50, 50]}
    scene = tmp_path / "anim.toml"
    scene.write_text(
        f'source = "{SAMPLE}"\ncolors = "{COLORS}"\nsize = [32, 32]\npreset = "draft"\n'
        '[[render]]\noutput = "still.png"\ncamera_position = [0, -300, 50]\n'
        "camera_focal_point = [-20, 50, 50]\ncamera_view_up = [0, 0, 1]\n"
        '[[render]]\noutput = "path_{frame}.png"\n'
        f"camera_path = [{_toml({'frame': 0, **cam})}, {_toml(turned)}]\n"
        'structure_keys = [{structure = "*", frame = 0, opacity = 0.25}, '
        '{structure = "*", frame = 2, opacity = 0.0}]\n'
    )
    code, out, err = run(capsys, "render", "--scene", str(scene), "--frames", "0-2")
    assert code == 0, err
    assert out.startswith("rendered 3 images in ")
    assert not (tmp_path / "path_2.png").exists()  # image 3 of the batch: not selected
    assert np.abs(read_png(tmp_path / "still.png").astype(int)
                  - read_png(tmp_path / "path_0.png").astype(int)).max() <= 1  # fmt: skip
    moved = np.abs(
        read_png(tmp_path / "path_1.png").astype(int) - read_png(tmp_path / "path_0.png")
    )
    assert moved.mean() > 2  # camera turned, structures half faded
    code, out, err = run(capsys, "render", "--scene", str(scene), "--frames", "3")
    assert code == 0, err
    assert np.all(read_png(tmp_path / "path_2.png") >= 254)  # opacity 0: nothing left
    record = json.loads((tmp_path / "path_2.png.json").read_text())
    assert record["frame"] == 2 and len(record["settings"]) == 32
    record = json.loads((tmp_path / "still.png.json").read_text())  # a batch's still has one
    assert record["frame"] == 0  # (test_batch_resume.py: a rerun skips it)


def _toml(table: dict) -> str:
    return "{" + ", ".join(f"{k} = {json.dumps(v)}" for k, v in table.items()) + "}"
