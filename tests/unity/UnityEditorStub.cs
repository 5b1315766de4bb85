// COMPILE CHECK ONLY - NOT UNITY.  The UnityEditor members engines/unity/Editor/WindedFaceEditor.cs
// uses, with Unity's names and signatures, so tests/test_unity_binding.py can compile it with Mono.
// Every member throws; the assembly is never run.
using System;

namespace UnityEditor
{
    public enum MessageType { None = 0, Info = 1, Warning = 2, Error = 3 }

    [AttributeUsage(AttributeTargets.Class)]
    public sealed class CustomEditor : Attribute { public CustomEditor(Type inspectedType) { } }

    public class Editor : UnityEngine.ScriptableObject
    {
        public UnityEngine.Object target { get { throw new NotImplementedException(); } }
        public virtual void OnInspectorGUI() { throw new NotImplementedException(); }
        public bool DrawDefaultInspector() { throw new NotImplementedException(); }
        public void Repaint() { throw new NotImplementedException(); }
    }

    public static class EditorGUILayout
    {
        public static void LabelField(string label, string label2, params UnityEngine.GUILayoutOption[] options) { throw new NotImplementedException(); }
        public static void HelpBox(string message, MessageType type) { throw new NotImplementedException(); }
    }
}
