// The C# side of tests/test_unity_binding.py: runs scripts written by the test through the Unity
// package's UnityEngine-free code (Winded.Native, the wrapper, WindedRig, WindedBlendShapes) on
// the built libwinded, and prints every output with round-trip precision for the test to compare
// with the C library (ctypes) and the Python reference.
//
//   mono WindedConformance.exe layout            struct sizes and field offsets
//   mono WindedConformance.exe tables            bone, ARKit and FACS tables (package vs library)
//   mono WindedConformance.exe match NAMES OUT   blend-shape name matching, one name a line
//   mono WindedConformance.exe run SCRIPT OUT    a script (commands below), one output line each
//   mono WindedConformance.exe bench POSES N     per-frame cost of the three C# paths (bench/unity_binding.py)
using System;
using System.Collections.Generic;
using System.Globalization;
using System.IO;
using System.Runtime.InteropServices;
using System.Text;
using Winded;

static class WindedConformance
{
    static readonly CultureInfo Inv = CultureInfo.InvariantCulture;

    static int Main(string[] args)
    {
        try
        {
            switch (args.Length > 0 ? args[0] : "")
            {
                case "layout": Layout(); return 0;
                case "tables": Tables(); return 0;
                case "match": Match(args[1], args[2]); return 0;
                case "run": return new Runner().Run(args[1], args[2]);
                case "bench": Bench(args[1], int.Parse(args[2], Inv)); return 0;
            }
            Console.Error.WriteLine("usage: WindedConformance.exe layout | tables | match NAMES OUT | run SCRIPT OUT");
            return 2;
        }
        catch (Exception e)
        {
            Console.Error.WriteLine(e.ToString());
            return 1;
        }
    }

    static void Offsets(Type t)
    {
        Console.WriteLine(t.Name + " size " + Marshal.SizeOf(t));
        foreach (var f in t.GetFields(System.Reflection.BindingFlags.Public | System.Reflection.BindingFlags.Instance))
            Console.WriteLine(t.Name + "." + f.Name + " " + Marshal.OffsetOf(t, f.Name));
    }

    static void Layout()
    {
        Offsets(typeof(WindedOptions));
        Offsets(typeof(WindedFrame));
        Offsets(typeof(WindedInfo64));
        Offsets(typeof(WindedInfo32));
        Console.WriteLine("LongIs32Bits " + Native.LongIs32Bits);
    }

    static void Tables()
    {
        Console.WriteLine("version " + WindedNames.Version + " " + WindedNames.RealBytes);
        for (int i = 0; i < Native.N_BONES; i++)
            Console.WriteLine("bone " + i + " " + WindedNames.Bones[i] + " " + WindedBones.Names[i] + " " +
                              WindedBones.ToUnity[i] + " " + WindedBones.FromUnity[WindedBones.ToUnity[i]] + " " +
                              WindedNames.BoneParent(i) + " " + WindedNames.BoneId(WindedBones.Names[i].ToLowerInvariant()));
        for (int i = 0; i < Native.N_ARKIT; i++)
            Console.WriteLine("arkit " + i + " " + WindedNames.Arkit[i] + " " + WindedBlendShapes.Arkit[i]);
        for (int i = 0; i < Native.N_FACS; i++) Console.WriteLine("facs " + i + " " + WindedNames.Facs[i]);
        Console.WriteLine("bone_id_unknown " + WindedNames.BoneId("Tail"));
    }

    static void Match(string names, string outPath)
    {
        var sb = new StringBuilder();
        foreach (string n in File.ReadAllLines(names, Encoding.UTF8))
        {
            int a = WindedBlendShapes.Match(n);
            sb.Append(a < 0 ? "-" : WindedBlendShapes.Arkit[a]).Append('\n');
        }
        File.WriteAllText(outPath, sb.ToString());
    }

    // A clip's world poses (winded-poses text, winded.native.write_poses) pushed N times, looped,
    // through: the raw P/Invoke call, WindedCharacter.PushWorld, and WindedRig (Unity-space floats
    // per bone, as WindedFace reads them from Transforms, converted and stepped).  Times after a
    // warm-up (JIT, the filter's first frames); one JSON object per path.
    static void Bench(string posesPath, int steps)
    {
        string[] lines = File.ReadAllLines(posesPath);
        string[] head = lines[0].Split(' ');
        int n = int.Parse(head[2], Inv), frames = int.Parse(head[3], Inv);
        double fps = double.Parse(head[4], Inv);
        string[] names = lines[1].Split(' ');
        var pos = new double[frames][];
        var rot = new double[frames][];
        var unity = new float[frames][];  // per bone x y z qx qy qz qw, Unity's space
        for (int k = 0; k < frames; k++)
        {
            string[] v = lines[2 + k].Split(' ');
            pos[k] = new double[3 * n];
            rot[k] = new double[4 * n];
            for (int i = 0; i < 3 * n; i++) pos[k][i] = double.Parse(v[i], Inv);
            for (int i = 0; i < 4 * n; i++) rot[k][i] = double.Parse(v[3 * n + i], Inv);
            unity[k] = new float[7 * n];
            for (int b = 0; b < n; b++)
            {
                float[] u = unity[k];
                u[7 * b] = (float)-pos[k][3 * b]; u[7 * b + 1] = (float)pos[k][3 * b + 1]; u[7 * b + 2] = (float)pos[k][3 * b + 2];
                u[7 * b + 3] = (float)rot[k][4 * b]; u[7 * b + 4] = (float)-rot[k][4 * b + 1];
                u[7 * b + 5] = (float)-rot[k][4 * b + 2]; u[7 * b + 6] = (float)rot[k][4 * b + 3];
            }
        }
        var ids = new int[n];
        var unityBones = new List<int>();
        for (int i = 0; i < n; i++)
        {
            ids[i] = WindedBones.Id(names[i]);
            unityBones.Add(WindedBones.ToUnity[ids[i]]);
        }
        const int warm = 300;
        var o = WindedOptions.Defaults();
        var sw = new System.Diagnostics.Stopwatch();
        double hr = 0;
        for (int path = 0; path < 3; path++)
        {
            var ch = new WindedCharacter(o, ids, pos[0], WindedPoseMode.World);
            var rig = new WindedRig(unityBones, o);
            WindedFrame f = new WindedFrame();
            for (int k = 0; k < warm + steps; k++)
            {
                if (k == warm) sw.Restart();
                int fk = k % frames;
                double t = k / fps;
                if (path == 0)
                {
                    if (Native.winded_character_push_world(ch.Handle, pos[fk], rot[fk], t, -1, out f) != 0) throw new Exception(ch.LastError);
                }
                else if (path == 1) f = ch.PushWorld(pos[fk], rot[fk], t);
                else
                {
                    float[] u = unity[fk];
                    for (int b = 0; b < n; b++)
                        rig.SetBone(b, u[7 * b], u[7 * b + 1], u[7 * b + 2], u[7 * b + 3], u[7 * b + 4], u[7 * b + 5], u[7 * b + 6]);
                    rig.Step(t, out f);
                }
            }
            sw.Stop();
            hr = f.hr_bpm;
            string name = path == 0 ? "Native.winded_character_push_world" : path == 1 ? "WindedCharacter.PushWorld" : "WindedRig.SetBone+Step";
            Console.WriteLine("{\"path\": \"" + name + "\", \"frames\": " + steps + ", \"us_per_frame\": " +
                              (1e6 * sw.Elapsed.TotalSeconds / steps).ToString("F4", Inv) + ", \"last_hr_bpm\": " + hr.ToString("F4", Inv) + "}");
            ch.Dispose();
            rig.Dispose();
        }
    }

    sealed class Runner
    {
        readonly StringBuilder outText = new StringBuilder();
        WindedOptions options = WindedOptions.Defaults();
        readonly List<WindedOptions> crowdOptions = new List<WindedOptions>();
        WindedRig rig;
        WindedCharacter character;
        WindedCrowd crowd, crowdSoa;
        WindedFaceStage face;
        WindedHeart heart;
        WindedFaceModel model;
        WindedMapping mapping;
        Dictionary<string, int> slotOfName;  // rig: script bone name -> slot
        string[] rigNames;
        WindedFrame last;

        // numbers travel as the hex of their bits ("h3ff0000000000000"): Mono's double.Parse and
        // ToString("R") are off by one ulp for about 1 value in 4,000 (measured), which the
        // bit-for-bit comparison with the C library would see
        static double D(string s)
        {
            if (s[0] == 'h') return BitConverter.Int64BitsToDouble(long.Parse(s.Substring(1), NumberStyles.HexNumber, Inv));
            if (s == "nan") return double.NaN;
            return double.Parse(s, NumberStyles.Float, Inv);
        }

        static double[] Ds(string[] w, int from, int n)
        {
            if (w[from] == "-") return null;
            var a = new double[n];
            for (int i = 0; i < n; i++) a[i] = D(w[from + i]);
            return a;
        }

        static string R(double v) { return "h" + BitConverter.DoubleToInt64Bits(v).ToString("x16", Inv); }

        void Frame(string tag, WindedFrame f)
        {
            last = f;
            var b = outText.Append(tag).Append(' ').Append(R(f.t_s));
            for (int i = 0; i < Native.N_COMPONENTS; i++) b.Append(' ').Append(R(f.Component(i)));
            for (int i = 0; i < Native.N_ARKIT; i++) b.Append(' ').Append(R(f.Arkit(i)));
            foreach (double v in new[] { f.breath_puff, f.gulp, f.breath_cycle, f.nhr, f.hr_bpm, f.vo2_ml_kg_min,
                                         f.respiration_rate_bpm, f.fatigue, f.epoc_ml_kg, f.energy_kcal, f.power_w_per_kg,
                                         f.power_w, f.work_j })
                b.Append(' ').Append(R(v));
            b.Append(' ').Append(f.at_rest).Append(' ').Append(f.fired).Append('\n');
        }

        void Values(string tag, double[] v)
        {
            outText.Append(tag);
            foreach (double x in v) outText.Append(' ').Append(R(x));
            outText.Append('\n');
        }

        void SetOption(ref WindedOptions o, string kv)
        {
            int eq = kv.IndexOf('=');
            string k = kv.Substring(0, eq), v = kv.Substring(eq + 1);
            switch (k)
            {
                case "age_years": o.age_years = D(v); break;
                case "sex": o.sex = int.Parse(v, Inv); break;
                case "height_m": o.height_m = D(v); break;
                case "height_given": o.height_given = int.Parse(v, Inv); break;
                case "mass_kg": o.mass_kg = D(v); break;
                case "training_level": o.training_level = D(v); break;
                case "hr_rest_bpm": o.hr_rest_bpm = D(v); break;
                case "hr_max_bpm": o.hr_max_bpm = D(v); break;
                case "vo2max_ml_kg_min": o.vo2max_ml_kg_min = D(v); break;
                case "expressiveness":
                    string[] e = v.Split(',');
                    for (int i = 0; i < 4; i++) o.SetExpressiveness(i, D(e[i]));
                    break;
                case "load_left_kg": o.load_left_kg = D(v); break;
                case "load_right_kg": o.load_right_kg = D(v); break;
                case "load_back_kg": o.load_back_kg = D(v); break;
                case "heart_model": o.heart_model = int.Parse(v, Inv); break;
                case "seed": o.seed = ulong.Parse(v, Inv); break;
                case "gap_s": o.gap_s = D(v); break;
                default: throw new ArgumentException("unknown option " + k);
            }
        }

        static int[] WindedIds(string[] w, int from)
        {
            var ids = new int[w.Length - from];
            for (int i = 0; i < ids.Length; i++) ids[i] = WindedBones.Id(w[from + i]);
            return ids;
        }

        WindedCharacter Current { get { return character ?? (rig == null ? null : rig.Character); } }

        public int Run(string script, string outPath)
        {
            int lineNo = 0;
            foreach (string line in File.ReadLines(script))
            {
                lineNo++;
                string[] w = line.Split(new[] { ' ' }, StringSplitOptions.RemoveEmptyEntries);
                if (w.Length == 0) continue;
                try
                {
                    Do(w);
                }
                catch (WindedException e)
                {
                    outText.Append("error ").Append((int)e.Status).Append(' ').Append(e.Message).Append('\n');
                }
                catch (ArgumentException e)
                {
                    outText.Append("argerror ").Append(e.Message.Split('\n')[0]).Append('\n');
                }
            }
            File.WriteAllText(outPath, outText.ToString());
            return 0;
        }

        void Do(string[] w)
        {
            switch (w[0])
            {
                case "options":
                    options = WindedOptions.Defaults();
                    for (int i = 1; i < w.Length; i++) SetOption(ref options, w[i]);
                    break;
                case "crowd_options":
                    var co = WindedOptions.Defaults();
                    for (int i = 1; i < w.Length; i++) SetOption(ref co, w[i]);
                    crowdOptions.Add(co);
                    break;
                case "rig":  // Unity HumanBodyBones names, in the order the poses give them
                {
                    rigNames = new string[w.Length - 1];
                    Array.Copy(w, 1, rigNames, 0, rigNames.Length);
                    var unity = new List<int>();
                    foreach (string n in rigNames) unity.Add(WindedBones.ToUnity[WindedBones.Id(n)]);
                    rig = new WindedRig(unity, options);
                    slotOfName = new Dictionary<string, int>();
                    for (int k = 0; k < rig.UnityBones.Length; k++)
                        slotOfName[WindedBones.Names[WindedBones.FromUnity[rig.UnityBones[k]]]] = k;
                    break;
                }
                case "pose":  // t, then per rig name: Unity-space x y z qx qy qz qw
                {
                    for (int i = 0; i < rigNames.Length; i++)
                    {
                        int o = 2 + 7 * i;
                        rig.SetBone(slotOfName[rigNames[i]], D(w[o]), D(w[o + 1]), D(w[o + 2]), D(w[o + 3]), D(w[o + 4]),
                                    D(w[o + 5]), D(w[o + 6]));
                    }
                    WindedFrame f;
                    if (rig.Step(D(w[1]), out f)) Frame("frame", f);
                    else outText.Append("skipped\n");
                    break;
                }
                case "character":  // world|local[+model], winded bone names (winded space, winded order)
                {
                    character = new WindedCharacter(options, WindedIds(w, 2), pendingRest,
                                                    w[1].StartsWith("local") ? WindedPoseMode.Local : WindedPoseMode.World,
                                                    w[1].EndsWith("+model") ? model : null);
                    break;
                }
                case "rest": pendingRest = Ds(w, 1, w.Length - 1); break;
                case "world":  // t gap pos (n*3) rot (n*4 | -)
                {
                    int n = character.BoneCount;
                    Frame("frame", character.PushWorld(Ds(w, 3, 3 * n), Ds(w, 3 + 3 * n, 4 * n), D(w[1]), (WindedGap)int.Parse(w[2])));
                    break;
                }
                case "world_short":  // one bone short: the wrapper refuses it before the library reads it
                    character.PushWorld(new double[3 * character.BoneCount - 3], null, D(w[1]));
                    break;
                case "local":  // t gap lpos (n*3|-) lrot (n*4) root_pos (3|-) root_rot (4|-)
                {
                    int n = character.BoneCount, p = 3;
                    double[] lp = Ds(w, p, 3 * n); p += lp == null ? 1 : 3 * n;
                    double[] lr = Ds(w, p, 4 * n); p += 4 * n;
                    double[] rp = Ds(w, p, 3); p += rp == null ? 1 : 3;
                    double[] rr = Ds(w, p, 4);
                    Frame("frame", character.PushLocal(lp, lr, rp, rr, D(w[1]), (WindedGap)int.Parse(w[2])));
                    break;
                }
                case "idle": Frame("frame", Current.Idle(D(w[1]))); break;
                case "joints": Values("joints", Current.Joints()); break;
                case "info":
                {
                    var i = Current.Info();
                    outText.Append("info ").Append(i.BoneCount).Append(' ').Append(i.SegmentCount).Append(' ')
                        .Append(R(i.StatureEstimateM)).Append(' ').Append(R(i.Scale)).Append(' ').Append(R(i.BodyMassKg))
                        .Append(' ').Append(R(i.DisplacedMassKg)).Append(' ').Append(i.Frames).Append(' ').Append(i.Gaps)
                        .Append(' ').Append(i.RejectedFrames).Append(' ').Append(i.InGap ? 1 : 0).Append(' ')
                        .Append(R(i.TLastS)).Append(' ').Append(i.Bytes).Append('\n');
                    break;
                }
                case "set_expressiveness": Current.SetExpressiveness(D(w[1]), D(w[2]), D(w[3]), D(w[4])); break;
                case "set_loads": Current.SetLoads(D(w[1]), D(w[2]), D(w[3])); break;
                case "set_measured_hr": Current.SetMeasuredHr(D(w[1])); break;
                case "set_nhr_target": Current.SetNhrTarget(D(w[1]), D(w[2])); break;
                case "facs": Values("facs", Current.Facs()); break;
                case "crowd":  // winded bone names; rest from the last `rest`
                    crowd = new WindedCrowd(crowdOptions.ToArray(), WindedIds(w, 1), pendingRest, WindedPoseMode.World);
                    break;
                case "crowd_world":  // t pos (N*n*3) rot (N*n*4 | -)
                {
                    int n = crowd.BoneCount * crowd.Count;
                    foreach (var f in crowd.PushWorld(Ds(w, 2, 3 * n), Ds(w, 2 + 3 * n, 4 * n), D(w[1]))) Frame("frame", f);
                    break;
                }
                case "crowd_soa":  // a second crowd of the same members, fed transposed poses
                    crowdSoa = new WindedCrowd(crowdOptions.ToArray(), WindedIds(w, 1), pendingRest, WindedPoseMode.World);
                    break;
                case "crowd_world_soa":  // t pos (n*3*N) rot (n*4*N)
                {
                    int n = crowdSoa.BoneCount * crowdSoa.Count;
                    foreach (var f in crowdSoa.PushWorldSoa(Ds(w, 2, 3 * n), Ds(w, 2 + 3 * n, 4 * n), D(w[1]))) Frame("frame_soa", f);
                    break;
                }
                case "crowd_member_info":
                {
                    var i = crowd.Member(int.Parse(w[1])).Info();
                    outText.Append("member ").Append(i.Frames).Append(' ').Append(R(i.BodyMassKg)).Append(' ')
                        .Append(R(i.DisplacedMassKg)).Append('\n');
                    break;
                }
                case "crowd_dispose_then_member":
                {
                    var m = crowd.Member(0);
                    crowd.Dispose();
                    try { m.Info(); outText.Append("member usable after dispose\n"); }
                    catch (ObjectDisposedException) { outText.Append("member disposed\n"); }
                    crowd = null;
                    break;
                }
                case "face_create":  // body_mass displaced dt [model]
                    face = new WindedFaceStage(options, D(w[1]), D(w[2]), D(w[3]), w.Length > 4 ? model : null);
                    break;
                case "face_push":  // power head trunk arms legs work nhr rr epoc dt
                    Frame("frame", face.Push(D(w[1]), D(w[2]), D(w[3]), D(w[4]), D(w[5]), D(w[6]), D(w[7]), D(w[8]), D(w[9]), D(w[10])));
                    break;
                case "heart_create": heart = new WindedHeart(options); break;
                case "heart_step": Frame("frame", heart.Step(D(w[1]), D(w[2]), D(w[3]), D(w[4]))); break;
                case "model_load": model = new WindedFaceModel(File.ReadAllBytes(w[1])); break;
                case "model_predict": Values("predict", model.Predict(Ds(w, 1, 4))); break;
                case "mapping":  // n_targets scale, then source:target:weight triples
                {
                    var s = new List<int>();
                    var t = new List<int>();
                    var wt = new List<double>();
                    for (int i = 3; i < w.Length; i++)
                    {
                        string[] x = w[i].Split(':');
                        s.Add(int.Parse(x[0]));
                        t.Add(int.Parse(x[1]));
                        wt.Add(D(x[2]));
                    }
                    mapping = new WindedMapping(s.ToArray(), t.ToArray(), wt.ToArray(), int.Parse(w[1]), D(w[2]));
                    break;
                }
                case "mapping_apply": Values("mapped", mapping.Apply(last)); break;
                case "dispose_all":
                    if (rig != null) rig.Dispose();
                    if (character != null) character.Dispose();
                    if (crowd != null) crowd.Dispose();
                    if (crowdSoa != null) crowdSoa.Dispose();
                    if (face != null) face.Dispose();
                    if (heart != null) heart.Dispose();
                    if (mapping != null) mapping.Dispose();
                    if (model != null) model.Dispose();
                    rig = null; character = null; crowd = null; crowdSoa = null; face = null; heart = null; mapping = null; model = null;
                    outText.Append("disposed\n");
                    break;
                default: throw new InvalidOperationException("unknown command " + w[0]);
            }
        }

        double[] pendingRest;
    }
}
