"""Motion stage: the `Motion` type every later stage reads, BVH, FBX, glTF/GLB, VRM and VRMA
reading, forward kinematics.

Public surface: `Motion`, `Skeleton`, `load_motion` (any format), `load_bvh`, `forward_kinematics`,
`motion_from_arrays` (world joint transforms held in memory, e.g. a Blender armature's evaluated
bones).
"""
from winded.motion.types import Motion, Skeleton

__all__ = ["Motion", "Skeleton", "load_motion", "load_bvh", "forward_kinematics", "motion_from_arrays"]


def __getattr__(name):  # lazy: keep `import winded.motion` light
    if name == "load_bvh":
        from winded.motion.bvh import load_bvh
        return load_bvh
    if name == "load_motion":
        from winded.motion.load import load_motion
        return load_motion
    if name == "forward_kinematics":
        from winded.motion.fk import forward_kinematics
        return forward_kinematics
    if name == "motion_from_arrays":
        from winded.motion.arrays import motion_from_arrays
        return motion_from_arrays
    raise AttributeError(name)
