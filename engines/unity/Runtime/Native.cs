// Winded.Native: the whole C API of libwinded (runtime/include/winded.h) as P/Invoke
// declarations, one per C function, same names, same argument order.  No UnityEngine here: this
// file compiles and runs on any .NET/Mono (the tests run it with Debian's Mono against the
// built library, tests/test_unity_binding.py).
//
// Marshalling choices (why each is blittable, so no call copies or allocates):
// - handles are SafeHandles (WindedHandles.cs): the runtime keeps a handle alive during a call
//   and frees it once; borrowed pointers (a crowd's member, a face model given to a character)
//   travel as IntPtr, since a SafeHandle argument cannot be NULL;
// - arrays are double[] / int[] (pinned, not copied, NULL when null); structs are passed by ref;
// - const char* results are IntPtr (the library owns them: a string return type would free
//   them), read with Native.Text();
// - C's `long` (winded_info's counters) is 4 bytes on Windows and on 32-bit platforms and 8 on
//   64-bit Linux/macOS/Android/iOS: two layouts, WindedInfo64 and WindedInfo32, picked at run
//   time by Native.LongIs32Bits (the tests compare both with the C compilers' offsetof).
using System;
using System.Runtime.InteropServices;

namespace Winded
{
    /// <summary>Return codes of every libwinded call (enum winded_status).</summary>
    public enum WindedStatus
    {
        Ok = 0,
        /// <summary>A NULL pointer, a size or an option out of range.</summary>
        Argument = 1,
        /// <summary>A frame that cannot be used (time not increasing by 0.1 ms, a NaN pose).</summary>
        Input = 2,
        /// <summary>A model or mapping buffer that is not valid.</summary>
        Format = 3,
        /// <summary>A call out of order (idle before the first frame).</summary>
        State = 4,
    }

    public enum WindedSex { Unspecified = 0, Female = 1, Male = 2 }

    public enum WindedHeartModel { Improved = 0, Paper = 1 }

    public enum WindedPoseMode
    {
        /// <summary>Frames carry local rotations (and optionally local positions) over the rest pose.</summary>
        Local = 0,
        /// <summary>Frames carry world positions (and optionally world rotations).</summary>
        World = 1,
    }

    /// <summary>winded_options: every option of `winded live` / the character file; NaN (or 0 for
    /// the flags) = default.  Fill it with <see cref="Defaults"/> (winded_options_init).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct WindedOptions
    {
        public double age_years;          // 10-100, default 30
        public int sex;                   // WindedSex
        public double height_m;           // 1.0-2.5; rescales the motion only if height_given
        public int height_given;
        public double mass_kg;            // 20-300, default 70
        public double training_level;     // Firstbeat activity class 0-10, default 5
        public double hr_rest_bpm;        // NaN: NetFit chart
        public double hr_max_bpm;         // NaN: Tanaka 2001
        public double vo2max_ml_kg_min;   // NaN: Jackson 1990
        public fixed double expressiveness[4]; // 0-5 each, default 1
        public double load_left_kg, load_right_kg, load_back_kg; // 0-200 each
        public int heart_model;           // WindedHeartModel
        public ulong seed;                // events' random stream
        public double gap_s;              // stream pause that counts as a gap, default 0.5 s

        /// <summary>The library's defaults (winded_options_init).</summary>
        public static WindedOptions Defaults()
        {
            var o = new WindedOptions();
            Native.winded_options_init(ref o);
            return o;
        }

        /// <summary>Expressiveness of mouth_stretch (0), mouth_open (1), eye_squint (2), brows (3).</summary>
        public double GetExpressiveness(int i)
        {
            Check4(i);
            fixed (double* p = expressiveness) return p[i];
        }

        public void SetExpressiveness(int i, double value)
        {
            Check4(i);
            fixed (double* p = expressiveness) p[i] = value;
        }

        static void Check4(int i)
        {
            if (i < 0 || i >= 4) throw new ArgumentOutOfRangeException("i", i, "expressiveness has 4 entries (0-3)");
        }
    }

    /// <summary>winded_frame: one output frame.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct WindedFrame
    {
        public double t_s;
        public fixed double components[Native.N_COMPONENTS]; // 0..1 (brows -1..1, + lowered)
        public fixed double arkit[Native.N_ARKIT];           // 0..1, winded_arkit_name(i)
        public double breath_puff, gulp, breath_cycle;       // event pulses 0..1; breathing cycle 0..1
        public double nhr, hr_bpm, vo2_ml_kg_min, respiration_rate_bpm, fatigue, epoc_ml_kg, energy_kcal;
        public double power_w_per_kg, power_w, work_j;
        public int at_rest;  // computed during a gap
        public int fired;    // bit 0: a breath puff started this frame, bit 1: a gulp

        /// <summary>ARKit weight i (0..51, Apple's order: Native.ArkitName(i)), 0..1.</summary>
        public double Arkit(int i)
        {
            if (i < 0 || i >= Native.N_ARKIT) throw new ArgumentOutOfRangeException("i", i, "ARKit has 52 shapes (0-51)");
            fixed (double* p = arkit) return p[i];
        }

        /// <summary>Component i: mouth_stretch, mouth_open, eye_squint, brows.</summary>
        public double Component(int i)
        {
            if (i < 0 || i >= Native.N_COMPONENTS) throw new ArgumentOutOfRangeException("i", i, "4 components (0-3)");
            fixed (double* p = components) return p[i];
        }

        /// <summary>The 52 ARKit weights copied into dst (length >= 52).</summary>
        public void CopyArkit(double[] dst)
        {
            if (dst == null || dst.Length < Native.N_ARKIT) throw new ArgumentException("needs 52 values", "dst");
            fixed (double* p = arkit) Marshal.Copy((IntPtr)p, dst, 0, Native.N_ARKIT);
        }

        public bool BreathPuffStarted { get { return (fired & 1) != 0; } }
        public bool GulpStarted { get { return (fired & 2) != 0; } }
    }

    /// <summary>winded_info where C's long is 8 bytes (64-bit Linux, macOS, Android, iOS).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct WindedInfo64
    {
        public int n_bones, n_segments;
        public double stature_estimate_m, scale, body_mass_kg, displaced_mass_kg;
        public long frames, gaps, rejected_frames;
        public int in_gap;
        public double t_last_s;
        public UIntPtr bytes;
    }

    /// <summary>winded_info where C's long is 4 bytes (Windows, 32-bit platforms).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct WindedInfo32
    {
        public int n_bones, n_segments;
        public double stature_estimate_m, scale, body_mass_kg, displaced_mass_kg;
        public int frames, gaps, rejected_frames;
        public int in_gap;
        public double t_last_s;
        public UIntPtr bytes;
    }

    /// <summary>The C API, one declaration per function of winded.h.</summary>
    public static class Native
    {
#if (UNITY_IOS || UNITY_WEBGL) && !UNITY_EDITOR
        public const string Library = "__Internal";  // linked statically into the player
#else
        public const string Library = "winded";      // libwinded.so / winded.dll / libwinded.dylib
#endif
        public const int VERSION_MAJOR = 1, VERSION_MINOR = 1;
        public const int N_BONES = 55, N_COMPONENTS = 4, N_ARKIT = 52, N_FACS = 17, ERROR_LEN = 256;
        const CallingConvention CC = CallingConvention.Cdecl;

        /// <summary>True where C's long is 4 bytes: Windows (LLP64) and every 32-bit platform.</summary>
        public static readonly bool LongIs32Bits = IntPtr.Size == 4 || Environment.OSVersion.Platform == PlatformID.Win32NT;

        /// <summary>A const char* of the library (NULL -> null).</summary>
        public static string Text(IntPtr p) { return p == IntPtr.Zero ? null : Marshal.PtrToStringAnsi(p); }

        /// <summary>The message in an err buffer of a create call.</summary>
        public static string Text(byte[] err)
        {
            int n = Array.IndexOf(err, (byte)0);
            return System.Text.Encoding.UTF8.GetString(err, 0, n < 0 ? err.Length : n);
        }

        // -- names ---------------------------------------------------------------------------------
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_version();
        /// <summary>sizeof the mechanics' real type: 8 (double), 4 in a WINDED_FLOAT32 build of the library.</summary>
        [DllImport(Library, CallingConvention = CC)] public static extern int winded_real_bytes();
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_bone_name(int id);
        [DllImport(Library, CallingConvention = CC)] public static extern int winded_bone_id([MarshalAs(UnmanagedType.LPStr)] string name);
        [DllImport(Library, CallingConvention = CC)] public static extern int winded_bone_parent(int id);
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_arkit_name(int i);
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_facs_name(int i);

        [DllImport(Library, CallingConvention = CC)] public static extern void winded_options_init(ref WindedOptions opts);

        // -- character -----------------------------------------------------------------------------
        /// <param name="model">IntPtr.Zero for the rules engine, else a loaded face model (kept by reference).</param>
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_create(ref WindedOptions opts, int n_bones, [In] int[] bones,
            [In] double[] rest_m, int mode, IntPtr model, out CharacterHandle out_, [Out] byte[] err, UIntPtr err_len);
        [DllImport(Library, CallingConvention = CC)] public static extern void winded_character_destroy(IntPtr ch);
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_character_error(CharacterHandle ch);
        [DllImport(Library, CallingConvention = CC, EntryPoint = "winded_character_info")]
        public static extern int winded_character_info(CharacterHandle ch, out WindedInfo64 info);
        [DllImport(Library, CallingConvention = CC, EntryPoint = "winded_character_info")]
        public static extern int winded_character_info(CharacterHandle ch, out WindedInfo32 info);
        /// <summary>gap: -1 by the time since the previous frame, 0 no gap, 1 the stream paused.</summary>
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_push_local(CharacterHandle ch, [In] double[] local_pos, [In] double[] local_rot,
            [In] double[] root_pos, [In] double[] root_rot, double t_s, int gap, out WindedFrame out_);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_push_world(CharacterHandle ch, [In] double[] pos, [In] double[] rot, double t_s,
            int gap, out WindedFrame out_);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_idle(CharacterHandle ch, double t_s, out WindedFrame out_);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_joints(CharacterHandle ch, [Out] double[] out_, int n_out);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_set_expressiveness(CharacterHandle ch, [In] double[] expressiveness);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_set_loads(CharacterHandle ch, double left_kg, double right_kg, double back_kg);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_set_measured_hr(CharacterHandle ch, double hr_bpm);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_character_set_nhr_target(CharacterHandle ch, double nhr, double tau_s);

        // -- crowd ---------------------------------------------------------------------------------
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_crowd_create(int n, [In] WindedOptions[] opts, int n_bones, [In] int[] bones,
            [In] double[] rest_m, int mode, out CrowdHandle out_, [Out] byte[] err, UIntPtr err_len);
        [DllImport(Library, CallingConvention = CC)] public static extern void winded_crowd_destroy(IntPtr crowd);
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_crowd_error(CrowdHandle crowd);
        /// <summary>pos (n x n_bones x 3), rot (n x n_bones x 4 or null) world poses; out: n frames.</summary>
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_crowd_push_world(CrowdHandle crowd, [In] double[] pos, [In] double[] rot, double t_s,
            [Out] WindedFrame[] out_);
        /// <summary>API 1.2: the same frame transposed, pos (n_bones x 3 x n), rot (n_bones x 4 x n, complete);
        /// the same results as winded_crowd_push_world.</summary>
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_crowd_push_world_soa(CrowdHandle crowd, [In] double[] pos, [In] double[] rot, double t_s,
            [Out] WindedFrame[] out_);
        /// <summary>Member i of the crowd (borrowed: never destroy it), or IntPtr.Zero.</summary>
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_crowd_member(CrowdHandle crowd, int i);

        // -- the face and heart stages alone ---------------------------------------------------------
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_face_create(ref WindedOptions opts, double body_mass_kg, double displaced_mass_kg,
            double dt_nominal_s, IntPtr model, out FaceHandle out_, [Out] byte[] err, UIntPtr err_len);
        [DllImport(Library, CallingConvention = CC)] public static extern void winded_face_destroy(IntPtr face);
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_face_error(FaceHandle face);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_face_push(FaceHandle face, double power_w, [In] double[] power_w_by_region, double work_j,
            double nhr, double respiration_rate_bpm, double epoc_ml_kg, double dt_s, ref WindedFrame out_);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_heart_create(ref WindedOptions opts, out HeartHandle out_, [Out] byte[] err, UIntPtr err_len);
        [DllImport(Library, CallingConvention = CC)] public static extern void winded_heart_destroy(IntPtr heart);
        [DllImport(Library, CallingConvention = CC)] public static extern IntPtr winded_heart_error(HeartHandle heart);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_heart_step(HeartHandle heart, double power_w_per_kg, double dt_s, double nhr_observed,
            double steer_gain, ref WindedFrame out_);

        // -- learned face model --------------------------------------------------------------------
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_face_model_load([In] byte[] data, UIntPtr size, out FaceModelHandle out_, [Out] byte[] err,
            UIntPtr err_len);
        [DllImport(Library, CallingConvention = CC)] public static extern void winded_face_model_destroy(IntPtr model);
        /// <summary>features: work_j, power_w, nhr, epoc_ml_kg -> 4 components, unclipped.</summary>
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_face_model_predict(FaceModelHandle model, [In] double[] features, [Out] double[] out_);

        // -- FACS and custom mapping tables -----------------------------------------------------------
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_facs(ref WindedFrame frame, [Out] double[] out_, int n_out);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_mapping_create(int n_entries, [In] int[] source, [In] int[] target, [In] double[] weight,
            int n_targets, double scale, out MappingHandle out_, [Out] byte[] err, UIntPtr err_len);
        [DllImport(Library, CallingConvention = CC)] public static extern void winded_mapping_destroy(IntPtr map);
        [DllImport(Library, CallingConvention = CC)]
        public static extern int winded_mapping_apply(MappingHandle map, ref WindedFrame frame, [Out] double[] out_, int n_out);
    }
}
