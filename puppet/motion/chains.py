"""Which DoFs move a frame: the DoFs of the joints on its path from the root (from the model data)."""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from puppet.kinematics import Skeleton


def chain_dofs(skeleton: Skeleton, frames: Iterable[str]) -> np.ndarray:
    """Sorted indices (``dof_names`` order) of the DoFs that move any of ``frames`` (joint or effector); a mimic
    joint on the path counts as the DoF it follows."""
    joints = {j.name: j for j in skeleton.joints}
    # a mimic DoF moves its frame through the independent DoF it follows
    source = {n: int(skeleton._mimic_src[i]) for i, n in enumerate(skeleton.all_dof_names)}
    attach = {e.name: e.joint for e in skeleton.effectors}
    out: set[int] = set()
    for name in frames:
        j: str | None = attach.get(name, name)
        while j is not None:
            joint = joints[j]
            out.update(source[d.name] for d in joint.dofs)
            j = joint.parent
    return np.array(sorted(out), dtype=int)
