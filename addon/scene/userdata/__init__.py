"""Your data in the atlas as Blender objects: points (cells) as instanced spheres
(:mod:`.points`), SWC neurons as tubes (:mod:`.neurons`), both in the atlas's millimetres as
children of its root, coloured as :mod:`...plan.userdata` says and clipped by the atlas's clip
objects (:mod:`.material`); :mod:`.apply` draws a render job's."""
