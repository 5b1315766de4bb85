// Unity's humanoid (Animator, HumanBodyBones) on winded's canonical bones, Unity's space on
// winded's, and WindedRig: what WindedFace does each frame, without UnityEngine (the tests run it
// on Mono with the shared clips written in Unity's space).
using System;
using System.Collections.Generic;

namespace Winded
{
    /// <summary>winded's 55 canonical bones and Unity's HumanBodyBones, one to one.</summary>
    public static class WindedBones
    {
        /// <summary>Bone names by winded id (libwinded's order: parents first, Hips = 0): Unity's
        /// HumanBodyBones names, which winded's canonical bones are (winded_bone_name).</summary>
        public static string[] Names { get { return WindedNames.Bones; } }

        /// <summary>(int)HumanBodyBones of each winded id: winded id i is Unity's bone ToUnity[i].
        /// Unity's enum (UnityEngine.HumanBodyBones): Hips 0, Left/RightUpperLeg 1-2, Left/RightLowerLeg
        /// 3-4, Left/RightFoot 5-6, Spine 7, Chest 8, Neck 9, Head 10, Left/RightShoulder 11-12,
        /// Left/RightUpperArm 13-14, Left/RightLowerArm 15-16, Left/RightHand 17-18, Left/RightToes
        /// 19-20, Left/RightEye 21-22, Jaw 23, left fingers 24-38 and right fingers 39-53 (Thumb, Index,
        /// Middle, Ring, Little; Proximal, Intermediate, Distal each), UpperChest 54 (added last, in
        /// Unity 5.6), LastBone 55.</summary>
        public static readonly int[] ToUnity =
        {
            0, 7, 1, 2, 8, 3, 4, 54, 5, 6, 9, 19, 11, 20, 12, 10, 13, 14, 21, 22, 23, 15, 16, 17, 18,
            24, 27, 30, 33, 36, 39, 42, 45, 48, 51, 25, 28, 31, 34, 37, 40, 43, 46, 49, 52, 26, 29, 32, 35, 38, 41, 44,
            47, 50, 53,
        };

        /// <summary>winded id of each (int)HumanBodyBones 0..54.</summary>
        public static readonly int[] FromUnity = Invert(ToUnity);

        /// <summary>Bones the library needs (winded.h): Hips, Head, both UpperArm, LowerArm, Hand,
        /// UpperLeg, LowerLeg, Foot.</summary>
        public static readonly string[] Required =
        {
            "Hips", "Head", "LeftUpperArm", "RightUpperArm", "LeftLowerArm", "RightLowerArm", "LeftHand", "RightHand",
            "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg", "RightLowerLeg", "LeftFoot", "RightFoot",
        };

        /// <summary>winded id of a name (case-insensitive), -1 if none.</summary>
        public static int Id(string name) { return WindedNames.BoneId(name); }

        static int[] Invert(int[] t)
        {
            var inv = new int[t.Length];
            for (int i = 0; i < t.Length; i++) inv[t[i]] = i;
            return inv;
        }
    }

    /// <summary>Unity's space (left-handed, Y up, m) to winded's (right-handed, Y up; a character
    /// faces +z with its left at +x), as winded.live.vmc does for VMC (Unity) streams: mirror x,
    /// M = diag(-1, 1, 1); positions (-x, y, z), quaternions R' = M R M = (x, -y, -z, w).  The map is
    /// its own inverse.</summary>
    public static class WindedSpace
    {
        public static void Position(double x, double y, double z, double[] dst, int bone)
        {
            dst[3 * bone] = -x;
            dst[3 * bone + 1] = y;
            dst[3 * bone + 2] = z;
        }

        public static void Rotation(double x, double y, double z, double w, double[] dst, int bone)
        {
            dst[4 * bone] = x;
            dst[4 * bone + 1] = -y;
            dst[4 * bone + 2] = -z;
            dst[4 * bone + 3] = w;
        }
    }

    /// <summary>One character on the bones an Animator has, fed in Unity's space: what WindedFace
    /// does per frame.  The first pose is the rest pose (libwinded's world mode); then one Step per
    /// frame with the bones' world positions and rotations.</summary>
    public sealed class WindedRig : IDisposable
    {
        /// <summary>(int)HumanBodyBones of slot k, in winded id order (the order the library wants).</summary>
        public readonly int[] UnityBones;
        /// <summary>winded id of slot k.</summary>
        public readonly int[] WindedIds;
        readonly double[] pos, rot;
        readonly WindedFaceModel model;
        WindedOptions options;
        WindedCharacter character;
        double lastT = double.NegativeInfinity;

        /// <summary>The time step below which a frame is skipped: the library needs times increasing
        /// by 0.1 ms (a paused game, Time.timeScale 0, repeats the time).</summary>
        public const double MinStepS = 1e-4;

        /// <param name="presentUnityBones">(int)HumanBodyBones of the bones the avatar has, any order.</param>
        public WindedRig(IEnumerable<int> presentUnityBones, WindedOptions options, WindedFaceModel model = null)
        {
            var ids = new List<int>();
            foreach (int u in presentUnityBones)
            {
                if (u < 0 || u >= Native.N_BONES) throw new ArgumentOutOfRangeException("presentUnityBones", u, "HumanBodyBones 0-54");
                int id = WindedBones.FromUnity[u];
                if (!ids.Contains(id)) ids.Add(id);
            }
            ids.Sort();
            var missing = new List<string>();
            foreach (string b in WindedBones.Required)
                if (!ids.Contains(WindedBones.Id(b))) missing.Add(b);
            if (missing.Count > 0)
                throw new ArgumentException("the avatar has no " + string.Join(", ", missing.ToArray()) +
                                            " (a Humanoid rig maps them; winded needs " + string.Join(", ", WindedBones.Required) + ")");
            WindedIds = ids.ToArray();
            UnityBones = new int[WindedIds.Length];
            for (int k = 0; k < WindedIds.Length; k++) UnityBones[k] = WindedBones.ToUnity[WindedIds[k]];
            pos = new double[3 * WindedIds.Length];
            rot = new double[4 * WindedIds.Length];
            this.options = options;
            this.model = model;
        }

        /// <summary>The character once the first pose arrived (null before).</summary>
        public WindedCharacter Character { get { return character; } }

        public WindedOptions Options { get { return options; } }

        /// <summary>Slot k's pose this frame, Unity world space: position (m), rotation (x, y, z, w).</summary>
        public void SetBone(int slot, double px, double py, double pz, double qx, double qy, double qz, double qw)
        {
            WindedSpace.Position(px, py, pz, pos, slot);
            WindedSpace.Rotation(qx, qy, qz, qw, rot, slot);
        }

        /// <summary>Push the pose set by SetBone at t_s; false (nothing pushed) when t_s is not
        /// MinStepS past the previous frame.  The first call makes the character with this pose as
        /// its rest pose.</summary>
        public bool Step(double tS, out WindedFrame frame)
        {
            if (character == null)
            {
                character = new WindedCharacter(options, WindedIds, pos, WindedPoseMode.World, model);
            }
            else if (tS - lastT < MinStepS)
            {
                frame = character.Frame;
                return false;
            }
            frame = character.PushWorld(pos, rot, tS);
            lastT = tS;
            return true;
        }

        /// <summary>Forget the character: the next Step starts a new one (new rest pose, rested body),
        /// e.g. after the character options changed.</summary>
        public void Restart(WindedOptions newOptions)
        {
            Dispose();
            options = newOptions;
            lastT = double.NegativeInfinity;
        }

        public void Dispose()
        {
            if (character != null) character.Dispose();
            character = null;
        }
    }
}
