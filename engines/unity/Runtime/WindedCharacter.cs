// The thin safe layer over Winded.Native: IDisposable classes owning SafeHandles, array sizes
// checked before the library reads them (a short array would otherwise be read past its end),
// failures as WindedException with the library's own message.  No UnityEngine here.
using System;

namespace Winded
{
    /// <summary>A call of libwinded failed; Message is the library's message (which field, what was expected).</summary>
    public sealed class WindedException : Exception
    {
        public readonly WindedStatus Status;

        public WindedException(WindedStatus status, string message) : base(message) { Status = status; }

        internal static void Throw(int rc, string message)
        {
            throw new WindedException((WindedStatus)rc, message ?? ("libwinded error " + rc));
        }

        internal static void Need(double[] a, int n, string name, bool mayBeNull)
        {
            if (a == null)
            {
                if (mayBeNull) return;
                throw new ArgumentNullException(name);
            }
            if (a.Length < n) throw new ArgumentException(name + " needs " + n + " values, got " + a.Length, name);
        }
    }

    /// <summary>How the library decides whether the stream paused before a frame.</summary>
    public enum WindedGap { Auto = -1, None = 0, Paused = 1 }

    /// <summary>winded_info with C's long widened: the same on every platform.</summary>
    public struct WindedCharacterInfo
    {
        public int BoneCount, SegmentCount;
        public double StatureEstimateM, Scale, BodyMassKg, DisplacedMassKg;
        public long Frames, Gaps, RejectedFrames;
        public bool InGap;
        /// <summary>Time of the last frame or idle step (NaN before the first).</summary>
        public double TLastS;
        public ulong Bytes;
    }

    /// <summary>Names of the library's bones, ARKit shapes and FACS action units.</summary>
    public static class WindedNames
    {
        static string[] arkit, facs, bones;

        public static string Version { get { return Native.Text(Native.winded_version()); } }

        /// <summary>8 for the reference build (double), 4 for a WINDED_FLOAT32 build of the plugin.</summary>
        public static int RealBytes { get { return Native.winded_real_bytes(); } }

        /// <summary>The 52 ARKit names in Apple's order (the index of WindedFrame.Arkit).</summary>
        public static string[] Arkit { get { return arkit ?? (arkit = Table(Native.N_ARKIT, Native.winded_arkit_name)); } }

        public static string[] Facs { get { return facs ?? (facs = Table(Native.N_FACS, Native.winded_facs_name)); } }

        /// <summary>The 55 bones by winded id (parents first; WindedBones has the Unity table).</summary>
        public static string[] Bones { get { return bones ?? (bones = Table(Native.N_BONES, Native.winded_bone_name)); } }

        /// <summary>Bone id of a name (case-insensitive), -1 if unknown.</summary>
        public static int BoneId(string name) { return name == null ? -1 : Native.winded_bone_id(name); }

        public static int BoneParent(int id) { return Native.winded_bone_parent(id); }

        static string[] Table(int n, Func<int, IntPtr> get)
        {
            var t = new string[n];
            for (int i = 0; i < n; i++) t[i] = Native.Text(get(i));
            return t;
        }
    }

    /// <summary>One character on one streamed skeleton (winded_character): push a pose per frame,
    /// read the face and the physiology.  One thread at a time; different characters are independent.</summary>
    public sealed class WindedCharacter : IDisposable
    {
        readonly CharacterHandle handle;
        readonly object owner;  // the crowd a member belongs to, kept alive with it
        WindedFrame frame;
        readonly double[] expressiveness = new double[4];

        public readonly int BoneCount;
        public readonly WindedPoseMode Mode;

        /// <param name="bones">winded ids (WindedBones; strictly increasing, Hips first) of the joints the frames carry.</param>
        /// <param name="restM">bones x 3: World, the rest pose's world positions (the first frame); Local,
        /// each bone's offset from its nearest present parent (the hips': its height).</param>
        /// <param name="model">null for the rules engine, else a learned face model (kept alive by the character).</param>
        public WindedCharacter(WindedOptions options, int[] bones, double[] restM, WindedPoseMode mode,
                               WindedFaceModel model = null)
        {
            if (bones == null) throw new ArgumentNullException("bones");
            WindedException.Need(restM, 3 * bones.Length, "restM", false);
            handle = ModelReaderHandle.Make(model, (IntPtr m, out CharacterHandle h, byte[] err, UIntPtr n) =>
                Native.winded_character_create(ref options, bones.Length, bones, restM, (int)mode, m, out h, err, n));
            BoneCount = bones.Length;
            Mode = mode;
        }

        internal WindedCharacter(CharacterHandle borrowed, object crowd, int nBones, WindedPoseMode mode)
        {
            handle = borrowed;
            owner = crowd;
            BoneCount = nBones;
            Mode = mode;
        }

        public CharacterHandle Handle { get { return handle; } }

        /// <summary>The output of the last push or idle call.</summary>
        public WindedFrame Frame { get { return frame; } }

        /// <summary>World positions (BoneCount x 3, m) and rotations (BoneCount x 4, x y z w; null: the
        /// swing of each bone toward its child) at t_s, in winded's space (WindedSpace converts Unity's).</summary>
        public WindedFrame PushWorld(double[] positionsM, double[] rotationsXyzw, double tS, WindedGap gap = WindedGap.Auto)
        {
            WindedException.Need(positionsM, 3 * BoneCount, "positionsM", false);
            WindedException.Need(rotationsXyzw, 4 * BoneCount, "rotationsXyzw", true);
            Check(Native.winded_character_push_world(handle, positionsM, rotationsXyzw, tS, (int)gap, out frame));
            return frame;
        }

        /// <summary>Local rotations (BoneCount x 4) over the rest pose; local positions (BoneCount x 3 or
        /// null = rest offsets; NaN rows too); root position (3) / rotation (4) of the model root or null.</summary>
        public WindedFrame PushLocal(double[] localPositionsM, double[] localRotationsXyzw, double[] rootPositionM,
                                     double[] rootRotationXyzw, double tS, WindedGap gap = WindedGap.Auto)
        {
            WindedException.Need(localPositionsM, 3 * BoneCount, "localPositionsM", true);
            WindedException.Need(localRotationsXyzw, 4 * BoneCount, "localRotationsXyzw", false);
            WindedException.Need(rootPositionM, 3, "rootPositionM", true);
            WindedException.Need(rootRotationXyzw, 4, "rootRotationXyzw", true);
            Check(Native.winded_character_push_local(handle, localPositionsM, localRotationsXyzw, rootPositionM,
                                                     rootRotationXyzw, tS, (int)gap, out frame));
            return frame;
        }

        /// <summary>No frame: the body rests until t_s (call it at ~30 Hz while the stream is silent).</summary>
        public WindedFrame Idle(double tS)
        {
            Check(Native.winded_character_idle(handle, tS, out frame));
            return frame;
        }

        /// <summary>World positions (BoneCount x 3, m, after the height rescale) of the last pose.</summary>
        public double[] Joints(double[] dst = null)
        {
            dst = dst ?? new double[3 * BoneCount];
            WindedException.Need(dst, 3 * BoneCount, "dst", false);
            Check(Native.winded_character_joints(handle, dst, dst.Length));
            return dst;
        }

        /// <summary>The face's scale per component (0-5 each): mouth_stretch, mouth_open, eye_squint, brows.</summary>
        public void SetExpressiveness(double mouthStretch, double mouthOpen, double eyeSquint, double brows)
        {
            expressiveness[0] = mouthStretch;
            expressiveness[1] = mouthOpen;
            expressiveness[2] = eyeSquint;
            expressiveness[3] = brows;
            Check(Native.winded_character_set_expressiveness(handle, expressiveness));
        }

        /// <summary>Loads picked up or dropped (kg, 0-200): the mechanics restart at the next frame.</summary>
        public void SetLoads(double leftKg, double rightKg, double backKg)
        {
            Check(Native.winded_character_set_loads(handle, leftKg, rightKg, backKg));
        }

        /// <summary>A measured heart rate (bpm) replaces the model's from the next step; NaN = back to the model.</summary>
        public void SetMeasuredHr(double hrBpm) { Check(Native.winded_character_set_measured_hr(handle, hrBpm)); }

        /// <summary>An NHR target (0..1) pulling the model with time constant tau_s; NaN = none.</summary>
        public void SetNhrTarget(double nhr, double tauS) { Check(Native.winded_character_set_nhr_target(handle, nhr, tauS)); }

        public WindedCharacterInfo Info()
        {
            var i = new WindedCharacterInfo();
            if (Native.LongIs32Bits)
            {
                WindedInfo32 r;
                Check(Native.winded_character_info(handle, out r));
                Fill(ref i, r.n_bones, r.n_segments, r.stature_estimate_m, r.scale, r.body_mass_kg, r.displaced_mass_kg);
                i.Frames = r.frames; i.Gaps = r.gaps; i.RejectedFrames = r.rejected_frames;
                i.InGap = r.in_gap != 0; i.TLastS = r.t_last_s; i.Bytes = (ulong)r.bytes;
            }
            else
            {
                WindedInfo64 r;
                Check(Native.winded_character_info(handle, out r));
                Fill(ref i, r.n_bones, r.n_segments, r.stature_estimate_m, r.scale, r.body_mass_kg, r.displaced_mass_kg);
                i.Frames = r.frames; i.Gaps = r.gaps; i.RejectedFrames = r.rejected_frames;
                i.InGap = r.in_gap != 0; i.TLastS = r.t_last_s; i.Bytes = (ulong)r.bytes;
            }
            return i;
        }

        static void Fill(ref WindedCharacterInfo i, int nb, int ns, double st, double sc, double bm, double dm)
        {
            i.BoneCount = nb; i.SegmentCount = ns; i.StatureEstimateM = st; i.Scale = sc; i.BodyMassKg = bm; i.DisplacedMassKg = dm;
        }

        /// <summary>FACS intensities of the last frame (17, WindedNames.Facs order).</summary>
        public double[] Facs(double[] dst = null)
        {
            dst = dst ?? new double[Native.N_FACS];
            WindedException.Need(dst, Native.N_FACS, "dst", false);
            Check(Native.winded_facs(ref frame, dst, dst.Length));
            return dst;
        }

        /// <summary>The handle's last error message.</summary>
        public string LastError { get { return Native.Text(Native.winded_character_error(handle)); } }

        void Check(int rc)
        {
            if (rc != 0) WindedException.Throw(rc, LastError);
        }

        public void Dispose()
        {
            if (owner == null) handle.Dispose();
        }
    }

    /// <summary>N characters on one skeleton layout, stepped by one call (winded_crowd).</summary>
    public sealed class WindedCrowd : IDisposable
    {
        readonly CrowdHandle handle;
        readonly WindedCharacter[] members;
        public readonly int Count, BoneCount;
        public readonly WindedPoseMode Mode;

        /// <summary>Frames of the last push, one per member.</summary>
        public readonly WindedFrame[] Frames;

        /// <param name="options">one per member.</param>
        /// <param name="restM">bones x 3, the rest pose every member shares (as WindedCharacter).</param>
        public WindedCrowd(WindedOptions[] options, int[] bones, double[] restM, WindedPoseMode mode)
        {
            if (options == null) throw new ArgumentNullException("options");
            if (bones == null) throw new ArgumentNullException("bones");
            WindedException.Need(restM, 3 * bones.Length, "restM", false);
            var err = new byte[Native.ERROR_LEN];
            CrowdHandle h;
            int rc = Native.winded_crowd_create(options.Length, options, bones.Length, bones, restM, (int)mode, out h, err,
                                                (UIntPtr)err.Length);
            if (rc != 0) WindedException.Throw(rc, Native.Text(err));
            handle = h;
            Count = options.Length;
            BoneCount = bones.Length;
            Mode = mode;
            Frames = new WindedFrame[Count];
            members = new WindedCharacter[Count];
        }

        /// <summary>World poses of every member: positions (Count x bones x 3), rotations (Count x bones x 4, or null).</summary>
        public WindedFrame[] PushWorld(double[] positionsM, double[] rotationsXyzw, double tS)
        {
            return Push(positionsM, rotationsXyzw, tS, false);
        }

        /// <summary>The same frame with the poses transposed (API 1.2, winded_crowd_push_world_soa): value c of
        /// bone j of member i at positionsM[(3 j + c) Count + i], rotationsXyzw[(4 j + c) Count + i] (required);
        /// the frames of PushWorld, bit for bit.</summary>
        public WindedFrame[] PushWorldSoa(double[] positionsM, double[] rotationsXyzw, double tS)
        {
            return Push(positionsM, rotationsXyzw, tS, true);
        }

        WindedFrame[] Push(double[] positionsM, double[] rotationsXyzw, double tS, bool transposed)
        {
            WindedException.Need(positionsM, 3 * BoneCount * Count, "positionsM", false);
            WindedException.Need(rotationsXyzw, 4 * BoneCount * Count, "rotationsXyzw", !transposed);
            int rc = transposed ? Native.winded_crowd_push_world_soa(handle, positionsM, rotationsXyzw, tS, Frames)
                                : Native.winded_crowd_push_world(handle, positionsM, rotationsXyzw, tS, Frames);
            if (rc != 0) WindedException.Throw(rc, Native.Text(Native.winded_crowd_error(handle)));
            return Frames;
        }

        /// <summary>Member i as a character (run-time changes, info, joints, idle); owned by the crowd.</summary>
        public WindedCharacter Member(int i)
        {
            if (i < 0 || i >= Count) throw new ArgumentOutOfRangeException("i", i, "the crowd has " + Count + " members");
            if (members[i] == null)
                members[i] = new WindedCharacter(new CharacterHandle(Native.winded_crowd_member(handle, i)), this, BoneCount, Mode);
            return members[i];
        }

        /// <summary>Frees every member; members handed out before throw ObjectDisposedException afterwards.</summary>
        public void Dispose()
        {
            foreach (var m in members)
                if (m != null) m.Handle.Dispose();  // borrowed: marks it closed, frees nothing
            handle.Dispose();
        }
    }

    /// <summary>A learned face model (the flat .wdface file of `python3 -m winded.native face-model`).
    /// Read-only after loading: any number of characters may share it.</summary>
    public sealed class WindedFaceModel : IDisposable
    {
        internal readonly FaceModelHandle Handle;

        public WindedFaceModel(byte[] data)
        {
            if (data == null) throw new ArgumentNullException("data");
            var err = new byte[Native.ERROR_LEN];
            FaceModelHandle h;
            int rc = Native.winded_face_model_load(data, (UIntPtr)data.Length, out h, err, (UIntPtr)err.Length);
            if (rc != 0) WindedException.Throw(rc, Native.Text(err));
            Handle = h;
        }

        /// <summary>work_j, power_w, nhr, epoc_ml_kg -> mouth_stretch, mouth_open, eye_squint, brows (unclipped).</summary>
        public double[] Predict(double[] features, double[] dst = null)
        {
            WindedException.Need(features, 4, "features", false);
            dst = dst ?? new double[4];
            WindedException.Need(dst, 4, "dst", false);
            int rc = Native.winded_face_model_predict(Handle, features, dst);
            if (rc != 0) WindedException.Throw(rc, "winded_face_model_predict failed");
            return dst;
        }

        public void Dispose() { Handle.Dispose(); }
    }

    /// <summary>A custom mapping table: sources (0 mouth_stretch .. 8 breath_cycle, winded.h) -> target columns.</summary>
    public sealed class WindedMapping : IDisposable
    {
        readonly MappingHandle handle;
        public readonly int TargetCount;

        public WindedMapping(int[] source, int[] target, double[] weight, int nTargets, double scale)
        {
            if (source == null || target == null || weight == null) throw new ArgumentNullException("source, target and weight");
            if (target.Length != source.Length || weight.Length != source.Length)
                throw new ArgumentException("source, target and weight must have the same length");
            var err = new byte[Native.ERROR_LEN];
            MappingHandle h;
            int rc = Native.winded_mapping_create(source.Length, source, target, weight, nTargets, scale, out h, err,
                                                  (UIntPtr)err.Length);
            if (rc != 0) WindedException.Throw(rc, Native.Text(err));
            handle = h;
            TargetCount = nTargets;
        }

        public double[] Apply(WindedFrame frame, double[] dst = null)
        {
            dst = dst ?? new double[TargetCount];
            WindedException.Need(dst, TargetCount, "dst", false);
            int rc = Native.winded_mapping_apply(handle, ref frame, dst, dst.Length);
            if (rc != 0) WindedException.Throw(rc, "winded_mapping_apply failed");
            return dst;
        }

        public void Dispose() { handle.Dispose(); }
    }

    /// <summary>The face stage alone (winded_face): for hosts that compute effort themselves.</summary>
    public sealed class WindedFaceStage : IDisposable
    {
        readonly FaceHandle handle;
        WindedFrame frame;
        readonly double[] regions = new double[4];

        public WindedFaceStage(WindedOptions options, double bodyMassKg, double displacedMassKg, double dtNominalS,
                               WindedFaceModel model = null)
        {
            handle = ModelReaderHandle.Make(model, (IntPtr m, out FaceHandle h, byte[] err, UIntPtr n) =>
                Native.winded_face_create(ref options, bodyMassKg, displacedMassKg, dtNominalS, m, out h, err, n));
        }

        /// <summary>Mechanics (W; by region head, trunk, arms, legs W; work over the last second J) and
        /// physiology (NHR, breaths/min, EPOC ml/kg) of a frame dt_s after the previous one.</summary>
        public WindedFrame Push(double powerW, double headW, double trunkW, double armsW, double legsW, double workJ,
                                double nhr, double respirationRateBpm, double epocMlKg, double dtS)
        {
            regions[0] = headW;
            regions[1] = trunkW;
            regions[2] = armsW;
            regions[3] = legsW;
            int rc = Native.winded_face_push(handle, powerW, regions, workJ, nhr, respirationRateBpm, epocMlKg, dtS, ref frame);
            if (rc != 0) WindedException.Throw(rc, Native.Text(Native.winded_face_error(handle)));
            return frame;
        }

        public void Dispose() { handle.Dispose(); }
    }

    /// <summary>The physiology step alone (winded_heart).</summary>
    public sealed class WindedHeart : IDisposable
    {
        readonly HeartHandle handle;
        WindedFrame frame;

        public WindedHeart(WindedOptions options)
        {
            var err = new byte[Native.ERROR_LEN];
            HeartHandle h;
            int rc = Native.winded_heart_create(ref options, out h, err, (UIntPtr)err.Length);
            if (rc != 0) WindedException.Throw(rc, Native.Text(err));
            handle = h;
        }

        /// <summary>Advance by dt_s under power held over the step (W/kg); nhrObserved NaN = the model,
        /// else a measured NHR (steerGain NaN) or a target pulled by steerGain (0..1).</summary>
        public WindedFrame Step(double powerWPerKg, double dtS, double nhrObserved = double.NaN, double steerGain = double.NaN)
        {
            int rc = Native.winded_heart_step(handle, powerWPerKg, dtS, nhrObserved, steerGain, ref frame);
            if (rc != 0) WindedException.Throw(rc, Native.Text(Native.winded_heart_error(handle)));
            return frame;
        }

        public void Dispose() { handle.Dispose(); }
    }
}
