"""Figure overlays (addon/image/): the scale bar's length against VTK's camera model, the
legend's exact swatch colours, the orientation letters, the SVG, and the same overlays in
stills and in every frame of a turntable or shard."""

from __future__ import annotations

import itertools
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from helpers import COLORS, SAMPLE, read_png, run

pytestmark = pytest.mark.render

SIZE = 160
CAMERA = ["--camera-position", "40", "-180", "30", "--camera-focal-point", "2", "4", "-3",
          "--camera-view-up", "0", "0", "1", "--camera-view-angle", "28"]  # fmt: skip
HIDDEN = ["--structure", "*=hidden"]


def _render(capsys, out: Path, *extra: str) -> np.ndarray:
    code, _, err = run(capsys, "render", str(SAMPLE), "--colors", str(COLORS), "-o", str(out),
                       "--size", str(SIZE), str(SIZE), "--preset", "draft", *extra)  # fmt: skip
    assert code == 0, err
    return read_png(out)[..., :3].astype(int)


def _vtk_pixels_per_mm(position, focal, view_up, angle: float, parallel: float | None) -> float:
    """Pixels per mm at the focal point's depth, from VTK's own camera: two points 1 mm
    apart across the view at the focal point, projected by vtkCamera's composite matrix."""
    from vtkmodules.vtkRenderingCore import vtkCamera

    cam = vtkCamera()
    cam.SetPosition(*position)
    cam.SetFocalPoint(*focal)
    cam.SetViewUp(*view_up)
    cam.SetViewAngle(angle)
    if parallel is not None:
        cam.ParallelProjectionOn()
        cam.SetParallelScale(parallel)
    cam.OrthogonalizeViewUp()
    matrix = cam.GetCompositeProjectionTransformMatrix(1.0, -1.0, 1.0)
    m = np.array([[matrix.GetElement(i, j) for j in range(4)] for i in range(4)])
    right = np.cross(np.subtract(focal, position), cam.GetViewUp())
    right = right / np.linalg.norm(right)
    ends = [np.append(focal, 1.0), np.append(np.add(focal, right), 1.0)]
    ndc = [(m @ p)[:2] / (m @ p)[3] for p in ends]
    return float(np.linalg.norm(ndc[1] - ndc[0])) * SIZE / 2.0


def _bar_length(image: np.ndarray) -> float:
    """The bar's length in pixels: in the row holding the longest run of dark pixels (the
    bar; the label's rows have gaps), that run's darkness with its partly covered ends."""
    dark = (255 - image.min(axis=-1)) / 255.0
    best = (0, 0, 0)  # run length, row, start
    for y, row in enumerate(dark):
        full = np.flatnonzero(row > 0.95)
        if not full.size:
            continue
        runs = np.split(full, np.flatnonzero(np.diff(full) > 1) + 1)
        longest = max(runs, key=len)
        if len(longest) > best[0]:
            best = (len(longest), y, int(longest[0]))
    n, y, x0 = best
    return float(dark[y, max(0, x0 - 1) : x0 + n + 1].sum())


@pytest.mark.parametrize("parallel", [None, 30.0])
def test_the_scale_bar_has_the_length_vtk_s_camera_gives(capsys, tmp_path, parallel):
    """10 mm at the focal distance (perspective) or at the parallel scale (orthographic),
    within 1 px of what vtkCamera's projection gives; the label says 10 mm."""
    ortho = [] if parallel is None else ["--orthographic", "--parallel-scale", str(parallel)]
    image = _render(capsys, tmp_path / "bar.png", *CAMERA, *HIDDEN, "--scale-bar", "10", *ortho)
    expected = 10 * _vtk_pixels_per_mm((40, -180, 30), (2, 4, -3), (0, 0, 1), 28.0, parallel)
    measured = _bar_length(image)
    print(f"scale bar: {measured:.2f} px, VTK's camera {expected:.2f} px")
    assert abs(measured - expected) <= 1.0
    assert image[:, : SIZE // 2].min() >= 250  # bottom-right: nothing on the left half


def test_auto_scale_bar_lengths_and_labels():
    from label_volumes.addon.image.scale_bar import auto_length_mm, bar_label

    assert auto_length_mm(0.1, 400) == 10.0  # 8 mm wanted: 10 is nearer than 5
    assert auto_length_mm(0.001, 300) == 0.05  # 60 um wanted: 50 um
    assert auto_length_mm(2.0, 1000) == 500.0
    assert [bar_label(v) for v in (5, 0.5, 0.02, 1000)] == ["5 mm", "500 µm", "20 µm", "1000 mm"]


def test_legend_swatches_are_the_table_colours_and_hidden_structures_have_none(capsys, tmp_path):
    """Every entry's swatch holds the table's colour exactly (no colour management), on a
    dark background; a hidden structure has no entry."""
    from label_volumes.addon.image.legend import legend_entries, legend_shapes, shown_structures
    from label_volumes.addon.image.raster import measure_text
    from label_volumes.addon.image.shapes import Rect
    from label_volumes.addon.plan.jobs import parse_structure_spec
    from label_volumes.convert.cache import cache_folder
    from label_volumes.convert.manifest import read_manifest

    hide = "left_*=hidden"
    image = _render(capsys, tmp_path / "legend.png", "--legend", "--structure", hide,
                    "--background", "0.1", "0.1", "0.1")  # fmt: skip
    table = {}
    for line in Path(COLORS).read_text().splitlines():
        parts = line.replace(",", " ").split()
        if len(parts) >= 5 and parts[0].isdigit():
            table[parts[1]] = tuple(int(v) for v in parts[2:5])

    manifest = read_manifest(cache_folder(Path(SAMPLE), Path(COLORS)))
    entries = legend_entries(manifest, shown_structures(manifest, [parse_structure_spec(hide)]))
    names = [e.name for e in entries]
    assert names and not any(n.startswith("left_") for n in names)
    assert "right_cerebral_cortex" in names
    for e in entries:
        assert e.color == table[e.name]
    swatches = [s for s in legend_shapes(entries, (SIZE, SIZE), "top-right", (255, 255, 255),
                                         measure_text) if isinstance(s, Rect)]  # fmt: skip
    assert len(swatches) == len(entries)
    for rect, entry in zip(swatches, entries, strict=True):
        inner = image[int(rect.y) + 1 : int(rect.y + rect.h) - 1,
                      int(rect.x) + 1 : int(rect.x + rect.w) - 1]  # fmt: skip
        assert inner.size and (inner == entry.color).all(), entry


def test_a_legend_of_selected_structures_and_a_group(tmp_path):
    """``--legend`` with selectors lists what they pick; a selector naming a group lists the
    group once, in its own colour."""
    from label_volumes.addon.image.legend import legend_entries, shown_structures
    from label_volumes.convert.manifest import Group, Manifest, Structure

    def s(label, name, parent, path, rgb):
        return Structure(label, name, [c / 255 for c in rgb], f"{label}.vdb", 10,
                         [[0, 0, 0], [1, 1, 1]], parent=parent, id_path=path)  # fmt: skip

    m = Manifest("x", "0", [2, 2, 2], [1, 1, 1], [0, 0, 0], np.eye(3).tolist(), "RAS",
                 np.eye(4).tolist(), 0.6, False, "t",
                 structures=[s(2, "a", 1, [1, 2], (10, 20, 30)),
                             s(3, "b", 1, [1, 3], (40, 50, 60)),
                             s(4, "c", None, [4], (70, 80, 90))],
                 groups=[Group(1, "cortex", [1.0, 0.0, 0.5], id_path=[1])])  # fmt: skip
    every = shown_structures(m, [])
    got = [(e.name, e.color) for e in legend_entries(m, every, "cortex, c")]
    assert got == [("cortex", (255, 0, 128)), ("c", (70, 80, 90))]
    assert [e.name for e in legend_entries(m, every, "*")] == ["a", "b", "c"]
    from label_volumes.addon.plan.jobs import parse_structure_spec

    hidden = [parse_structure_spec("cortex/**=hidden")]
    assert [e.name for e in legend_entries(m, shown_structures(m, hidden), "cortex,c")] == ["c"]


def _view(name: str, space: str):
    from label_volumes.addon.plan.views import standard_view

    return standard_view(name, [-10, -10, -10], [10, 10, 10], space)


@pytest.mark.parametrize("space", ["RAS", "LPS"])
def test_orientation_letters_follow_the_anatomy(space):
    """From the front (anterior view) the subject's right is on the image's left and
    superior up, whichever way the atlas's world axes run; from the top, anterior is up."""
    from label_volumes.addon.image.axes import axes_shapes
    from label_volumes.addon.image.shapes import Line, Text

    def arrows(view: str) -> dict[str, tuple[float, float]]:
        shapes = axes_shapes(_view(view, space), space, (200, 200), "bottom-left", (0, 0, 0),
                             lambda t, s: (s * 0.6 * len(t), s))  # fmt: skip
        lines = [s for s in shapes if isinstance(s, Line)]
        letters = [s.text for s in shapes if isinstance(s, Text)]
        return {t: (ln.x1 - ln.x0, ln.y1 - ln.y0) for t, ln in zip(letters, lines, strict=True)}

    front = arrows("anterior")
    right = "R" if space == "RAS" else "L"  # the letter at world +x
    dx, _ = front[right]
    assert (dx < 0) == (right == "R")  # R points to the image's left seen from the front
    assert front["S"][1] < 0 and abs(front["S"][0]) < 1e-6  # superior: up
    assert ("A" if space == "RAS" else "P") not in front  # along the view: left out
    top = arrows("superior")
    forward = "A" if space == "RAS" else "P"
    assert (top[forward][1] < 0) == (forward == "A")


def test_mirrored_file_and_twin_get_the_same_letters(capsys, tmp_path, monkeypatch):
    """The same view of a mirrored NIfTI and its right-handed twin: the axes' pixels match."""
    pytest.importorskip("nibabel")
    from test_mirrored import CAMERA as TWIN_CAMERA
    from test_mirrored import _twins

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    table = tmp_path / "t.txt"
    table.write_text("1,box,230,60,40\n2,core,40,80,230\n3,slab,60,200,90\n")
    pos, neg = _twins(tmp_path)
    out = []
    for src in (pos, neg):
        png = tmp_path / f"{src.name}.png"
        code, _, err = run(capsys, "render", str(src), "--colors", str(table), "-o", str(png),
                           "--size", "96", "96", "--preset", "draft", *TWIN_CAMERA, "--axes",
                           "--axes-corner", "top-left", "--structure", "*=hidden")  # fmt: skip
        assert code == 0, err
        out.append(read_png(png)[:48, :48, :3].astype(int))
    assert (out[0] < 128).sum() > 20  # the triad is drawn
    assert np.abs(out[0] - out[1]).max() <= 1


def test_svg_holds_the_render_and_each_overlay(capsys, tmp_path):
    image = tmp_path / "fig.png"
    _render(capsys, image, "--scale-bar", "5", "--legend", "right_*", "--axes", "--svg")
    root = ET.parse(image.with_suffix(".svg")).getroot()
    ns = "{http://www.w3.org/2000/svg}"
    assert root.get("width") == str(SIZE) and root.get("height") == str(SIZE)
    (picture,) = root.iter(f"{ns}image")
    assert picture.get("href").startswith("data:image/png;base64,")
    texts = [t.text for t in root.iter(f"{ns}text")]
    assert "5 mm" in texts and "right_cerebral_cortex" in texts
    assert not any(t.startswith("left_") for t in texts if t)
    assert len(list(root.iter(f"{ns}line"))) >= 2  # the triad's arrows
    mode = image.with_suffix(".svg").stat().st_mode & 0o777
    assert mode == image.stat().st_mode & 0o777  # readable as the image is


def test_overlays_are_the_same_in_a_still_and_every_frame_and_shard(tmp_path):
    """A turntable's frames carry the overlays: frame 0 is the still of the same camera
    pixel for pixel, a shard renders its frame as the whole run does."""
    base = [sys.executable, "-m", "label_volumes", "render", str(SAMPLE), "--colors",
            str(COLORS), "--size", "96", "96", "--preset", "draft", *CAMERA,
            "--scale-bar", "10", "--legend", "brainstem"]  # fmt: skip
    env_free = {"capture_output": True, "text": True, "timeout": 300}
    still = subprocess.run([*base, "-o", str(tmp_path / "still.png")], **env_free)
    turn = subprocess.run([*base, "-o", str(tmp_path / "t_{frame}.png"), "--turntable", "2"],
                          **env_free)  # fmt: skip
    (tmp_path / "shard").mkdir()
    shard = subprocess.run([*base, "-o", str(tmp_path / "shard" / "t_{frame}.png"),
                            "--turntable", "2", "--shard", "2/2"], **env_free)  # fmt: skip
    for proc in (still, turn, shard):
        assert proc.returncode == 0, proc.stderr
    a, f0, f1 = (read_png(tmp_path / n)[..., :3] for n in ("still.png", "t_0.png", "t_1.png"))
    assert np.array_equal(a, f0)
    assert np.array_equal(f1, read_png(tmp_path / "shard" / "t_1.png")[..., :3])
    bar = (slice(70, 96), slice(48, 96))  # the bar and its label: the same in both frames
    assert np.array_equal(f0[bar], f1[bar]) and (f0[bar] < 100).any()


def test_overlays_need_a_png_and_corners_of_their_own(capsys, tmp_path):
    cases = [
        (["-o", str(tmp_path / "a.jpg"), "--scale-bar"], "--scale-bar is drawn into PNG images"),
        (["-o", str(tmp_path / "a.png"), "--axes", "--legend", "--legend-corner",
          "bottom-left"], "the legend and the axes are both in the bottom-left corner"),
        (["-o", str(tmp_path / "a.png"), "--svg"], "--svg writes the overlays"),
        (["-o", str(tmp_path / "a.png"), "--parallel-scale", "3"],
         "--parallel-scale needs --orthographic"),
        (["-o", str(tmp_path / "a.png"), "--scale-bar", "-2"], "scale_bar must be a length"),
        (["-o", str(tmp_path / "a.png"), "--legend", "nothing_here"],
         "--legend 'nothing_here' matches no structure"),
    ]  # fmt: skip
    for args, words in cases:
        code, out, err = run(capsys, "render", str(SAMPLE), "--colors", str(COLORS), *args)
        assert code == 2 and out == "", err
        assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not list(tmp_path.glob("*.png")) and not list(tmp_path.glob("*.jpg"))


def test_overlay_colour_stands_out_on_the_background():
    from label_volumes.addon.image.shapes import contrast_color

    assert contrast_color((1, 1, 1)) == (0, 0, 0)
    assert contrast_color((0.05, 0.05, 0.1)) == (255, 255, 255)
    assert contrast_color(None) == (0, 0, 0)


def test_annotation_points_at_the_visible_part_s_projected_centre(capsys, tmp_path):
    """``--annotate brainstem``: the leader line ends at the projected centre of the
    structure's occupied cells (what the clips keep), by VTK's camera model, within 1.5 px;
    a clip plane through it moves the end to the kept half's centre."""
    from label_volumes.addon.plan.vtk_camera import VtkCamera, project_vtk
    from label_volumes.addon.scene.framing import occupied_cells
    from label_volumes.convert.cache import cache_folder
    from label_volumes.convert.manifest import read_manifest

    cam = VtkCamera((40, -180, 30), (2, 4, -3), (0, 0, 1), 28.0)
    only = ["--structure", "*=hidden", "--structure", "brainstem=visible", "--opacity", "0"]
    for clip in ([], ["--clip-plane", "0", "0", "0", "0", "0", "1"]):
        out = tmp_path / f"a{len(clip)}.png"
        image = _render(capsys, out, *CAMERA, *only, "--annotate", "brainstem", *clip)
        manifest = read_manifest(cache_folder(Path(SAMPLE), Path(COLORS)))
        s = next(s for s in manifest.structures if s.name == "brainstem")
        lows, highs = occupied_cells(*s.bbox_world, s.occupancy)
        centres = (lows + highs) / 2
        if clip:
            centres = centres[centres[:, 2] >= 0]
        x, y = project_vtk(centres.mean(axis=0), cam, SIZE, SIZE)
        dark = image.max(axis=-1) < 60
        near = dark[int(y) - 1 : int(y) + 2, int(x) - 1 : int(x) + 2]
        assert near.any(), (x, y)
        assert 0 < x < SIZE and 0 < y < SIZE
        text = dark[:, :20] if x < SIZE / 2 else dark[:, -20:]
        assert text.any()  # the name, at the nearer edge


def test_labels_in_a_column_never_overlap():
    from label_volumes.addon.image.annotate import annotation_shapes
    from label_volumes.addon.image.shapes import Text

    anchors = [(f"s{n}", 30.0, 50.0 + n * 0.5) for n in range(12)]  # all at about one height
    shapes = annotation_shapes(anchors, (300, 200), (0, 0, 0), lambda t, s: (6.0 * len(t), s))
    ys = sorted(s.y for s in shapes if isinstance(s, Text))
    assert len(ys) == 12
    assert min(b - a for a, b in itertools.pairwise(ys)) >= 9 * 1.35 - 1e-6
    assert ys[0] > 0 and ys[-1] < 200


def test_a_legend_beside_the_picture_widens_the_image(capsys, tmp_path):
    """``--legend-corner beside``: the picture stays as rendered, the legend sits in a strip
    of the background's colour to its right, its swatches in the table's colours."""
    from label_volumes.addon.image.legend import beside_width, legend_entries, shown_structures
    from label_volumes.addon.image.raster import measure_text
    from label_volumes.convert.cache import cache_folder
    from label_volumes.convert.manifest import read_manifest

    bg = ["--background", "0.2", "0.4", "0.6"]
    plain = _render(capsys, tmp_path / "plain.png", *CAMERA, *bg)
    image = _render(capsys, tmp_path / "beside.png", *CAMERA, *bg, "--legend",
                    "--legend-corner", "beside")  # fmt: skip
    manifest = read_manifest(cache_folder(Path(SAMPLE), Path(COLORS)))
    entries = legend_entries(manifest, shown_structures(manifest, []))
    extra = beside_width(entries, (SIZE, SIZE), measure_text)
    assert image.shape[:2] == (SIZE, SIZE + extra) and extra > 20
    assert np.array_equal(image[:, :SIZE], plain)
    strip = image[:, SIZE:]
    assert (strip == (51, 102, 153)).all(axis=-1).mean() > 0.5  # the background's colour
    for e in entries:
        assert (strip == e.color).all(axis=-1).sum() >= 4, e.name


def test_the_legend_lists_point_groups_in_their_sphere_colours(tmp_path):
    from label_volumes.addon.image.overlays import frame_overlays
    from label_volumes.addon.image.shapes import Rect, Text
    from label_volumes.addon.plan.jobs import RenderJob
    from label_volumes.addon.plan.userdata.job import legend_entries as point_entries
    from label_volumes.addon.plan.vtk_camera import VtkCamera
    from label_volumes.convert.manifest import Manifest

    cells = tmp_path / "cells.csv"
    cells.write_text("x,y,z,group\n0,0,0,astrocytes\n1,1,1,neurons\n2,2,2,astrocytes\n")
    job = RenderJob(source=tmp_path, output=tmp_path / "a.png", points=[cells], legend="*")
    m = Manifest("x", "0", [2, 2, 2], [1, 1, 1], [0, 0, 0], np.eye(3).tolist(), "RAS",
                 np.eye(4).tolist(), 0.6, False, "t")  # fmt: skip
    cam = VtkCamera((0, -50, 0), (0, 0, 0), (0, 0, 1))
    shapes = frame_overlays(job, m, cam, measure=lambda t, s: (6.0 * len(t), s)).shapes
    names = [s.text for s in shapes if isinstance(s, Text)]
    swatches = [s.color for s in shapes if isinstance(s, Rect)]
    expected = point_entries(job)
    assert names == [e.name for e in expected] == ["astrocytes", "neurons"]
    assert swatches == [tuple(e.color) for e in expected]
