// WindedFace: put it on a character with a Humanoid Animator, pick the face mesh(es), press
// play.  Each frame, after the Animator posed the skeleton (LateUpdate), it reads the humanoid
// bones' world transforms, steps the character (WindedRig: Unity's space -> winded's, libwinded's
// world-pose mode, the first pose as the rest pose) and writes the 52 ARKit weights to every blend
// shape whose name matches (WindedBlendShapes).  Kept thin on purpose: everything but the
// transform reads and SetBlendShapeWeight is in UnityEngine-free code that the tests run on Mono;
// this file itself is only compiled there (against a stub of the few UnityEngine types it uses),
// never run: it needs the Unity editor or a player.
using System;
using System.Collections.Generic;
using UnityEngine;

namespace Winded
{
    [AddComponentMenu("Winded/Winded Face")]
    [DisallowMultipleComponent]
    [DefaultExecutionOrder(10000)]  // after other LateUpdates that move bones (IK, look-at)
    public sealed class WindedFace : MonoBehaviour
    {
        [Tooltip("The Humanoid Animator whose bones drive the face (empty: the one on this GameObject or its children).")]
        public Animator animator;

        [Tooltip("Meshes whose blend shapes get the ARKit weights (matched by name, case and underscores ignored).")]
        public SkinnedMeshRenderer[] faceMeshes = new SkinnedMeshRenderer[0];

        [Tooltip("The blend-shape weight of a full shape (100 for FBX imports; 1 for meshes authored 0..1).")]
        public float fullWeight = 100f;

        [Header("Person")]
        [Range(10, 100)] public float ageYears = 30f;
        public WindedSex sex = WindedSex.Unspecified;
        [Range(20, 300)] public float massKg = 70f;
        [Tooltip("Firstbeat activity class 0-10 (5 = exercises 1-3 h a week).")]
        [Range(0, 10)] public float trainingLevel = 5f;
        [Tooltip("Rescale the motion to this stature (else the skeleton's own size is the person's).")]
        public bool heightGiven;
        [Range(1.0f, 2.5f)] public float heightM = 1.75f;
        [Tooltip("0: from the NetFit chart.")] public float hrRestBpm;
        [Tooltip("0: Tanaka 2001 (208 - 0.7 age).")] public float hrMaxBpm;
        [Tooltip("0: Jackson 1990.")] public float vo2maxMlKgMin;
        public WindedHeartModel heartModel = WindedHeartModel.Improved;

        [Header("Face")]
        [Range(0, 5)] public float mouthStretch = 1f;
        [Range(0, 5)] public float mouthOpen = 1f;
        [Range(0, 5)] public float eyeSquint = 1f;
        [Range(0, 5)] public float brows = 1f;
        [Tooltip("Seed of the breath puffs and gulps (the same seed, the same event times).")]
        public int seed;

        [Header("Loads (kg), changeable in play mode")]
        [Range(0, 200)] public float loadLeftKg;
        [Range(0, 200)] public float loadRightKg;
        [Range(0, 200)] public float loadBackKg;

        [Header("Heart rate from outside (play mode)")]
        [Tooltip("A measured heart rate (a wearable) replaces the model's.")]
        public bool useMeasuredHr;
        public float measuredHrBpm = 120f;

        [Tooltip("A stream pause longer than this (s) counts as a rest.")]
        public float gapSeconds = 0.5f;

        WindedRig rig;
        Transform[] bones;
        readonly List<ShapeTarget> targets = new List<ShapeTarget>();
        WindedFrame frame;
        bool warned, hrSent;
        float sentLeft, sentRight, sentBack, sentHr;
        float[] sentExpr = new float[4];

        struct ShapeTarget
        {
            public SkinnedMeshRenderer mesh;
            public int shape, arkit;
        }

        /// <summary>The last frame: 52 ARKit weights, components, HR, NHR, breathing, fatigue, power.</summary>
        public WindedFrame Frame { get { return frame; } }

        public double HeartRateBpm { get { return frame.hr_bpm; } }

        /// <summary>Blend shapes driven (over all face meshes).</summary>
        public int MatchedShapeCount { get { return targets.Count; } }

        /// <summary>The character (null before the first frame), for run-time calls of the wrapper.</summary>
        public WindedCharacter Character { get { return rig == null ? null : rig.Character; } }

        /// <summary>The Inspector's values as the library's options.</summary>
        public WindedOptions BuildOptions()
        {
            var o = WindedOptions.Defaults();
            o.age_years = ageYears;
            o.sex = (int)sex;
            o.mass_kg = massKg;
            o.training_level = trainingLevel;
            o.height_given = heightGiven ? 1 : 0;
            o.height_m = heightM;
            o.hr_rest_bpm = hrRestBpm > 0 ? hrRestBpm : double.NaN;
            o.hr_max_bpm = hrMaxBpm > 0 ? hrMaxBpm : double.NaN;
            o.vo2max_ml_kg_min = vo2maxMlKgMin > 0 ? vo2maxMlKgMin : double.NaN;
            o.SetExpressiveness(0, mouthStretch);
            o.SetExpressiveness(1, mouthOpen);
            o.SetExpressiveness(2, eyeSquint);
            o.SetExpressiveness(3, brows);
            o.load_left_kg = loadLeftKg;
            o.load_right_kg = loadRightKg;
            o.load_back_kg = loadBackKg;
            o.heart_model = (int)heartModel;
            o.seed = unchecked((ulong)seed);
            o.gap_s = gapSeconds;
            return o;
        }

        void OnEnable()
        {
            if (animator == null) animator = GetComponentInChildren<Animator>();
            if (animator == null || !animator.isHuman)
            {
                Debug.LogError("WindedFace on " + name + ": needs an Animator with a Humanoid avatar", this);
                enabled = false;
                return;
            }
            var present = new List<int>();
            for (int u = 0; u < Native.N_BONES; u++)
                if (animator.GetBoneTransform((HumanBodyBones)u) != null) present.Add(u);
            try
            {
                rig = new WindedRig(present, BuildOptions());
            }
            catch (DllNotFoundException)
            {
                Debug.LogError("WindedFace: the native plugin (libwinded) is not in the package's Plugins folder for this " +
                               "platform; build it with engines/unity/build-plugin.sh (engines/unity/README.md)", this);
                enabled = false;
                return;
            }
            catch (Exception e)
            {
                Debug.LogError("WindedFace on " + name + ": " + e.Message, this);
                enabled = false;
                return;
            }
            // slot k is the bone of HumanBodyBones value rig.UnityBones[k] (winded's order)
            bones = new Transform[rig.UnityBones.Length];
            for (int k = 0; k < bones.Length; k++) bones[k] = animator.GetBoneTransform((HumanBodyBones)rig.UnityBones[k]);
            MatchShapes();
            sentExpr = new[] { mouthStretch, mouthOpen, eyeSquint, brows };
            sentLeft = loadLeftKg; sentRight = loadRightKg; sentBack = loadBackKg;
            hrSent = warned = false;
        }

        void MatchShapes()
        {
            targets.Clear();
            foreach (SkinnedMeshRenderer r in faceMeshes)
            {
                if (r == null || r.sharedMesh == null) continue;
                Mesh m = r.sharedMesh;
                for (int s = 0; s < m.blendShapeCount; s++)
                {
                    int a = WindedBlendShapes.Match(m.GetBlendShapeName(s));
                    if (a >= 0) targets.Add(new ShapeTarget { mesh = r, shape = s, arkit = a });
                }
            }
            if (targets.Count == 0)
                Debug.LogWarning("WindedFace on " + name + ": no blend shape of the face meshes has an ARKit name " +
                                 "(eyeBlinkLeft, jawOpen, ...); the character is computed, nothing is shown", this);
        }

        void LateUpdate()
        {
            if (rig == null) return;
            for (int k = 0; k < bones.Length; k++)
            {
                Vector3 p = bones[k].position;
                Quaternion q = bones[k].rotation;
                rig.SetBone(k, p.x, p.y, p.z, q.x, q.y, q.z, q.w);
            }
            try
            {
                SendChanges();
                if (!rig.Step(Time.timeAsDouble, out frame)) return;  // paused: the time did not move
            }
            catch (WindedException e)
            {
                if (!warned) Debug.LogWarning("WindedFace on " + name + ": " + e.Message + " (frame skipped)", this);
                warned = true;
                return;
            }
            foreach (ShapeTarget t in targets) t.mesh.SetBlendShapeWeight(t.shape, (float)frame.Arkit(t.arkit) * fullWeight);
        }

        // the Inspector's run-time changes: expressiveness, loads, a measured heart rate
        void SendChanges()
        {
            WindedCharacter c = rig.Character;
            if (c == null) return;
            if (sentExpr[0] != mouthStretch || sentExpr[1] != mouthOpen || sentExpr[2] != eyeSquint || sentExpr[3] != brows)
            {
                c.SetExpressiveness(mouthStretch, mouthOpen, eyeSquint, brows);
                sentExpr = new[] { mouthStretch, mouthOpen, eyeSquint, brows };
            }
            if (sentLeft != loadLeftKg || sentRight != loadRightKg || sentBack != loadBackKg)
            {
                c.SetLoads(loadLeftKg, loadRightKg, loadBackKg);  // the options held the first ones
                sentLeft = loadLeftKg; sentRight = loadRightKg; sentBack = loadBackKg;
            }
            if (useMeasuredHr != hrSent || (useMeasuredHr && sentHr != measuredHrBpm))
            {
                c.SetMeasuredHr(useMeasuredHr ? measuredHrBpm : double.NaN);
                hrSent = useMeasuredHr;
                sentHr = measuredHrBpm;
            }
        }

        /// <summary>Start over: a new rest pose (the current one) and a rested body, with the
        /// Inspector's options (age, mass, heart model, ... apply only at a start).</summary>
        public void Restart()
        {
            if (rig != null) rig.Restart(BuildOptions());
        }

        void OnDisable()
        {
            if (rig != null) rig.Dispose();
            rig = null;
        }
    }
}
