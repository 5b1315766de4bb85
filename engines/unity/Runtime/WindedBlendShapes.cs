// Blend-shape names to ARKit shapes, the rules of winded's Python side
// (winded.retarget.canonical_arkit_name and winded.export.heads.types.match_arkit_names; the tests
// compare the two on the same names), plus one for Unity: FBX files from Maya name their shapes
// "<deformer>.<shape>" ("blendShape1.jawOpen"), so a name that does not match is tried again
// without its prefix up to the last '.'.  No UnityEngine here (the names come from libwinded).
using System;
using System.Collections.Generic;
using System.Text;

namespace Winded
{
    public static class WindedBlendShapes
    {
        /// <summary>Apple's 52 ARKit names in their order (winded_arkit_name).</summary>
        public static string[] Arkit { get { return WindedNames.Arkit; } }

        static Dictionary<string, int> keys;

        static Dictionary<string, int> Keys()
        {
            if (keys != null) return keys;
            var k = new Dictionary<string, int>();
            for (int i = 0; i < Arkit.Length; i++) k[Letters(Arkit[i])] = i;
            return keys = k;
        }

        // lower-case, ASCII letters only (Python: re.sub(r"[^a-z]", "", s.lower()))
        static string Letters(string s)
        {
            var b = new StringBuilder(s.Length);
            foreach (char c in s.ToLowerInvariant())
                if (c >= 'a' && c <= 'z') b.Append(c);
            return b.ToString();
        }

        static bool IsSep(char c) { return c == '_' || c == '.' || c == '-' || char.IsWhiteSpace(c); }

        /// <summary>ARKit index of a spelling ('eyeBlink_L', 'EyeBlinkLeft', 'EYE_BLINK_LEFT',
        /// 'eye-blink.L' -> eyeBlinkLeft), -1 if none (winded.retarget.canonical_arkit_name).</summary>
        public static int Canonical(string name)
        {
            if (name == null) return -1;
            string s = name.Trim();
            // a trailing separator + L/R is the side (Python: [_.\s-]([LR])$, any case)
            if (s.Length >= 2 && IsSep(s[s.Length - 2]) && (char.ToUpperInvariant(s[s.Length - 1]) == 'L' ||
                                                            char.ToUpperInvariant(s[s.Length - 1]) == 'R'))
                s = s.Substring(0, s.Length - 2) + (char.ToUpperInvariant(s[s.Length - 1]) == 'L' ? "Left" : "Right");
            int i;
            return Keys().TryGetValue(Letters(s), out i) ? i : -1;
        }

        // Python: re.search(r"(?i)(?:[_.\s-]?(left|right|l|r))$", n).start(), -1 if none
        static int SideStart(string n)
        {
            string lower = n.ToLowerInvariant();
            for (int start = 0; start < n.Length; start++)
            {
                int p = start;
                if (IsSep(n[p])) p++;
                string rest = lower.Substring(p);
                if (rest == "left" || rest == "right" || rest == "l" || rest == "r") return start;
                if (p != start)
                {
                    rest = lower.Substring(start);  // the separator is optional
                    if (rest == "left" || rest == "right" || rest == "l" || rest == "r") return start;
                }
            }
            return -1;
        }

        /// <summary>ARKit index a mesh's shape drives, -1 if none (match_arkit_names): a sided name
        /// whose unsided form is an unsided ARKit shape (the ICT FaceKit's browInnerUp_L / _R,
        /// cheekPuff_L / _R) takes that shape's full weight; then the Unity rule (prefix before '.').</summary>
        public static int Match(string name)
        {
            int c = MatchPython(name);
            if (c < 0 && name != null)
            {
                int dot = name.LastIndexOf('.');
                if (dot >= 0 && dot < name.Length - 1) c = MatchPython(name.Substring(dot + 1));
            }
            return c;
        }

        static int MatchPython(string n)
        {
            if (n == null) return -1;
            int c = Canonical(n);
            if (c >= 0) return c;
            int m = SideStart(n);
            if (m > 0)
            {
                c = Canonical(n.Substring(0, m));
                if (c >= 0 && (Keys().ContainsKey(Letters(Arkit[c] + "Left")) || Keys().ContainsKey(Letters(Arkit[c] + "Right"))))
                    c = -1;  // a sided shape must keep its side
            }
            return c;
        }

        /// <summary>For each of a mesh's shape names, the ARKit index it takes (-1: left alone).</summary>
        public static int[] MatchAll(IList<string> names)
        {
            var r = new int[names.Count];
            for (int i = 0; i < r.Length; i++) r[i] = Match(names[i]);
            return r;
        }
    }
}
