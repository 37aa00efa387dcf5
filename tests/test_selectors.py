"""Structure selectors over an atlas's hierarchy (issue 17, item 8): a group's name or acronym
is its subtree (``grey`` = ``grey/**``), ``NAME/*`` its direct children, and a selector that
matches nothing suggests close names."""

from __future__ import annotations

from pathlib import Path

import pytest

from label_volumes.convert.errors import ArgumentError
from label_volumes.convert.manifest import Group, Manifest, Structure
from label_volumes.convert.tables import hierarchy

#: label, acronym, name, id_path; groups have no voxels. VISp has voxels and two layers below.
GROUPS = [
    (997, "root", "root", [997]),
    (8, "grey", "Basic cell groups and regions", [997, 8]),
    (315, "Isocortex", "Isocortex", [997, 8, 315]),
    (1089, "HPF", "Hippocampal formation", [997, 8, 1089]),  # nothing below it has voxels
]
STRUCTURES = [
    (385, "VISp", "Primary visual area", [997, 8, 315, 385]),
    (593, "VISp1", "Primary visual area, layer 1", [997, 8, 315, 385, 593]),
    (821, "VISp2/3", "Primary visual area, layer 2/3", [997, 8, 315, 385, 821]),
    (985, "MOp", "Primary motor area", [997, 8, 315, 985]),
    (614454277, "MOs6x", "Secondary motor area, deep", [997, 8, 315, 614454277]),
    (1009, "fiber tracts", "fiber tracts", [997, 1009]),
    (3_000_000_000, "BIG", "Beyond int32", [997, 3_000_000_000]),
]
CORTEX = [385, 593, 821, 985, 614454277]


def manifest() -> Manifest:
    """A hierarchical manifest (BrainGlobe-like) built in code."""
    eye = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
    m = Manifest("x.tiff", "0", [4, 4, 4], [1.0] * 3, [0.0] * 3, [r[:3] for r in eye[:3]],
                 "RAS", eye, 0.6, False, "test")  # fmt: skip
    for label, acronym, name, path in STRUCTURES:
        parent = path[-2] if len(path) > 1 else None
        m.structures.append(Structure(label, name, [1.0, 0, 0], f"s/{label}.vdb", 1,
                                      [[0, 0, 0], [0, 0, 0]], acronym, parent, path))  # fmt: skip
    for label, acronym, name, path in GROUPS:
        parent = path[-2] if len(path) > 1 else None
        m.groups.append(Group(label, name, [0.5] * 3, acronym, parent, path))
    return m


def flat() -> Manifest:
    """A flat label field's manifest (no hierarchy): three structures."""
    m = manifest()
    m.groups = []
    m.structures = [
        Structure(label, name, [1.0, 0, 0], f"s/{label}.vdb", 1, [[0, 0, 0], [0, 0, 0]])
        for label, name in ((2, "left_cerebral_cortex"), (3, "right_cerebral_cortex"),
                            (100, "brainstem"))
    ]  # fmt: skip
    return m


def selected(selector: str, m: Manifest | None = None) -> list[int]:
    return sorted(hierarchy.structures_selected(m or manifest(), selector))


@pytest.mark.parametrize(
    ("selector", "labels"),
    [
        ("grey", CORTEX),  # a group by acronym: its subtree
        ("GREY", CORTEX),
        ("Basic cell groups and regions", CORTEX),  # ... by name
        ("315", CORTEX),  # ... by label
        ("isocortex", CORTEX),
        ("grey/**", CORTEX),  # the same as the explicit subtree
        ("root", sorted([*CORTEX, 1009, 3_000_000_000])),
        ("VISp", [385]),  # a structure with voxels: itself only
        ("VISp/**", [385, 593, 821]),
        ("VISp/*", [593, 821]),  # its children only
        ("Isocortex/*", [385, 985, 614454277]),  # direct children, not VISp's layers
        ("grey/*", CORTEX),  # a child that is a group stands for its subtree
        ("root/*", sorted([*CORTEX, 1009, 3_000_000_000])),
        ("Primary visual area/*", [593, 821]),
        ("VISp2/3", [821]),  # a slash inside an acronym is no selector syntax
        ("VISp2/*", [821]),  # no VISp2: a glob over the names and acronyms
        ("Primary*", [385, 593, 821, 985]),
        ("3000000000", [3_000_000_000]),
        ("HPF", []),  # a group with no voxels below it
        ("MOp/*", []),  # no children
        ("nothing", []),
    ],
)
def test_selectors_over_the_hierarchy(selector, labels) -> None:
    assert selected(selector) == labels


def test_flat_atlas_selectors_are_unchanged() -> None:
    m = flat()
    assert selected("left_*", m) == [2]
    assert selected("*cerebral*", m) == [2, 3]
    assert selected("BRAINSTEM", m) == [100]
    assert selected("100", m) == [100] and selected("7", m) == []
    assert selected("brainstem/*", m) == [] and selected("brainstem/**", m) == [100]


@pytest.mark.parametrize(
    ("selector", "hint"),
    [
        ("Isocortx", "; did you mean 'Isocortex'?"),
        ("isocortx/**", "; did you mean 'Isocortex'?"),
        ("Isocortx/*", "; did you mean 'Isocortex'?"),
        ("fiber tract", "; did you mean 'fiber tracts'?"),
        (
            "Primary visual aera",
            "; did you mean 'Primary visual area', 'Primary visual area, "
            "layer 1' or 'Primary visual area, layer 2/3'?",
        ),  # the closest first
        ("MOs6", "; did you mean 'MOs6x'?"),  # MOp: 0.57, under difflib's 0.6
        ("VISp4", "; did you mean 'VISp', 'VISp1' or 'VISp2/3'?"),
        ("zzzz", ""),  # nothing close
        ("7", ""),
        ("MOp/*", ""),  # the name matched: it has no children
        ("HPF", ""),  # a group with nothing below: no close name either
    ],
)
def test_did_you_mean(selector, hint) -> None:
    assert hierarchy.did_you_mean(manifest(), selector) == hint


def test_no_close_name_on_the_sample_for_the_usual_typos() -> None:
    m = flat()
    assert hierarchy.did_you_mean(m, "nomatch") == ""
    assert hierarchy.did_you_mean(m, "nothing*") == ""
    assert hierarchy.did_you_mean(m, "brainstm") == "; did you mean 'brainstem'?"
    # a part of names (too short for difflib's similarity): the names holding it
    assert hierarchy.did_you_mean(m, "cortex") == (
        "; did you mean 'left_cerebral_cortex' or 'right_cerebral_cortex'?"
    )
    assert hierarchy.did_you_mean(m, "stem/**") == "; did you mean 'brainstem'?"
    assert hierarchy.did_you_mean(m, "*cortx*") == ""  # globs are not searched as parts
    assert hierarchy.did_you_mean(m, "left_cerebral_cortx") == (
        "; did you mean 'left_cerebral_cortex' or 'right_cerebral_cortex'?"
    )


# --------------------------------------------------------------------------- in Blender


@pytest.fixture
def brainglobe(blender, tmp_path):
    """The BrainGlobe classic test atlas converted and loaded."""
    pytest.importorskip("tifffile")
    from label_volumes.addon.scene import atlas as atlas_mod
    from label_volumes.convert.pipeline import convert

    from zarr_fixtures import write_brainglobe_classic

    convert(write_brainglobe_classic(tmp_path / "atlas"), tmp_path / "out")
    return atlas_mod.load_atlas(tmp_path / "out")


def _job(tmp_path: Path, *specs: str):
    from label_volumes.addon.plan.jobs import RenderJob, parse_structure_spec

    return RenderJob(
        tmp_path, tmp_path / "x.png", structures=[parse_structure_spec(s) for s in specs]
    )


def _visible(atlas) -> list[int]:
    from label_volumes.addon.scene import surfaces

    return sorted(v for v, obj in atlas.structures.items() if surfaces.structure_visible(obj))


def test_a_group_hides_its_subtree_in_a_render_job(brainglobe, tmp_path) -> None:
    from label_volumes.addon.scene.build import apply_looks

    apply_looks(brainglobe, _job(tmp_path, "grey=hidden"))
    assert _visible(brainglobe) == [1009, 3_000_000_000]
    apply_looks(brainglobe, _job(tmp_path, "root=hidden", "Isocortex/*=visible"))
    assert _visible(brainglobe) == [385, 985, 614454277]
    apply_looks(brainglobe, _job(tmp_path, "*=hidden", "root/*=visible", "grey=hidden"))
    assert _visible(brainglobe) == [1009, 3_000_000_000]


def test_a_selector_matching_nothing_suggests_close_names(brainglobe, tmp_path) -> None:
    from label_volumes.addon.scene.build import apply_looks

    with pytest.raises(ArgumentError) as info:
        apply_looks(brainglobe, _job(tmp_path, "Isocortx/**=0.5"))
    assert str(info.value) == (
        "--structure 'Isocortx/**' matches no structure; did you mean 'Isocortex'?"
    )
    with pytest.raises(ArgumentError) as info:
        apply_looks(brainglobe, _job(tmp_path, "VISp/*=0.5"))  # no layers in this atlas
    assert str(info.value) == "--structure 'VISp/*' matches no structure"


def test_animation_keys_use_the_same_selectors(brainglobe, tmp_path) -> None:
    """structure_keys go through the same selectors: a group's key fades its subtree."""
    from label_volumes.addon.plan.animation import parse_keys
    from label_volumes.addon.plan.frames import frame_of
    from label_volumes.addon.scene.build import apply_looks

    job = _job(tmp_path)
    job.frames = 2
    job.output = tmp_path / "f_{frame}.png"
    job.structure_keys = parse_keys(
        "structure_keys", [{"structure": "grey", "frame": 1, "visible": False}], "here"
    )
    apply_looks(brainglobe, frame_of(job, 1).job)
    assert _visible(brainglobe) == [1009, 3_000_000_000]
