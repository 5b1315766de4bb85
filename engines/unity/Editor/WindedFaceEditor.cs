// The WindedFace Inspector: the character options (the default Inspector), then which blend
// shapes of the picked face meshes winded drives (and which ARKit shapes none of them has), and
// in play mode the live heart rate, NHR, breathing and power.  Compiled by the tests against a
// stub of UnityEditor (compile check only); never run outside the editor.
using System.Collections.Generic;
using UnityEditor;
using UnityEngine;

namespace Winded.Editor
{
    [CustomEditor(typeof(WindedFace))]
    public sealed class WindedFaceEditor : UnityEditor.Editor
    {
        public override void OnInspectorGUI()
        {
            DrawDefaultInspector();
            var face = (WindedFace)target;
            if (Application.isPlaying)
            {
                WindedFrame f = face.Frame;
                EditorGUILayout.LabelField("Heart rate", f.hr_bpm.ToString("F1") + " bpm (NHR " + f.nhr.ToString("F2") + ")");
                EditorGUILayout.LabelField("Breathing", f.respiration_rate_bpm.ToString("F1") + " /min, fatigue " + f.fatigue.ToString("F2"));
                EditorGUILayout.LabelField("Power", f.power_w_per_kg.ToString("F2") + " W/kg");
                EditorGUILayout.LabelField("Blend shapes driven", face.MatchedShapeCount.ToString());
                if (GUILayout.Button("Restart (new rest pose, rested body, the options above)")) face.Restart();
                Repaint();
                return;
            }
            var found = new HashSet<int>();
            int driven = 0;
            foreach (SkinnedMeshRenderer r in face.faceMeshes)
            {
                if (r == null || r.sharedMesh == null) continue;
                for (int s = 0; s < r.sharedMesh.blendShapeCount; s++)
                {
                    int a = WindedBlendShapes.Match(r.sharedMesh.GetBlendShapeName(s));
                    if (a < 0) continue;
                    found.Add(a);
                    driven++;
                }
            }
            if (driven == 0)
            {
                EditorGUILayout.HelpBox("Pick the face mesh: none of the Face Meshes has a blend shape with an ARKit name " +
                                        "(eyeBlinkLeft, jawOpen, ...; case and underscores are ignored).", MessageType.Warning);
                return;
            }
            var missing = new List<string>();
            for (int i = 0; i < WindedBlendShapes.Arkit.Length; i++)
                if (!found.Contains(i)) missing.Add(WindedBlendShapes.Arkit[i]);
            EditorGUILayout.HelpBox(driven + " blend shapes driven (" + found.Count + " of 52 ARKit shapes)" +
                                    (missing.Count > 0 ? "; not on the meshes: " + string.Join(", ", missing.ToArray()) : ""),
                                    missing.Count > 0 ? MessageType.Info : MessageType.None);
        }
    }
}
