"""Structures out of the scene while their combined volume renders (scene/combined/parking.py):
gone from the scene inside, back in their own collections after, also after an error."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers import COLORS, SAMPLE


def test_structures_leave_the_scene_for_the_render_and_come_back(blender, tmp_path, monkeypatch):
    from label_volumes.addon.plan.jobs import RenderJob
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.scene.combined.parking import members_parked

    bpy = blender
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    job = RenderJob(source=Path(SAMPLE), colors=Path(COLORS), output=tmp_path / "a.png",
                    size=(16, 16))  # fmt: skip
    scene = bpy.data.scenes[0]
    atlas = build_scene(job, scene, {})
    structures = list(atlas.structures.values())
    homes = {o.name: [c.name for c in o.users_collection] for o in structures}
    with members_parked(scene) as n:
        assert n == len(structures) == 12
        inside = {o.name for o in scene.objects}
        assert not inside & set(homes)
        assert any(o.type == "VOLUME" and o.name.endswith("combined") for o in scene.objects)
    assert {o.name: [c.name for c in o.users_collection] for o in structures} == homes
    assert all(o.parent == atlas.root for o in structures)
    with pytest.raises(RuntimeError, match="in the render"), members_parked(scene):
        raise RuntimeError("in the render")
    assert {o.name: [c.name for c in o.users_collection] for o in structures} == homes
    assert not [c for c in bpy.data.collections if c.name.startswith("Label Volumes structures")]
