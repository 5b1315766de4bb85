// COMPILE CHECK ONLY - NOT UNITY.  The few UnityEngine types and members that
// engines/unity/Runtime/WindedFace.cs uses, with the same names and signatures as Unity's
// (UnityEngine 2020.2+; HumanBodyBones with Unity's enum values), so that tests/test_unity_binding.py
// can compile the MonoBehaviour with Debian's Mono.  Nothing here behaves like Unity: every
// member throws, and the resulting assembly is never run.  It proves that WindedFace.cs is valid
// C# against this API surface, not that it works in the editor.
using System;

namespace UnityEngine
{
    public enum HumanBodyBones
    {
        Hips = 0, LeftUpperLeg = 1, RightUpperLeg = 2, LeftLowerLeg = 3, RightLowerLeg = 4, LeftFoot = 5, RightFoot = 6,
        Spine = 7, Chest = 8, Neck = 9, Head = 10, LeftShoulder = 11, RightShoulder = 12, LeftUpperArm = 13,
        RightUpperArm = 14, LeftLowerArm = 15, RightLowerArm = 16, LeftHand = 17, RightHand = 18, LeftToes = 19,
        RightToes = 20, LeftEye = 21, RightEye = 22, Jaw = 23,
        LeftThumbProximal = 24, LeftThumbIntermediate = 25, LeftThumbDistal = 26,
        LeftIndexProximal = 27, LeftIndexIntermediate = 28, LeftIndexDistal = 29,
        LeftMiddleProximal = 30, LeftMiddleIntermediate = 31, LeftMiddleDistal = 32,
        LeftRingProximal = 33, LeftRingIntermediate = 34, LeftRingDistal = 35,
        LeftLittleProximal = 36, LeftLittleIntermediate = 37, LeftLittleDistal = 38,
        RightThumbProximal = 39, RightThumbIntermediate = 40, RightThumbDistal = 41,
        RightIndexProximal = 42, RightIndexIntermediate = 43, RightIndexDistal = 44,
        RightMiddleProximal = 45, RightMiddleIntermediate = 46, RightMiddleDistal = 47,
        RightRingProximal = 48, RightRingIntermediate = 49, RightRingDistal = 50,
        RightLittleProximal = 51, RightLittleIntermediate = 52, RightLittleDistal = 53,
        UpperChest = 54, LastBone = 55,
    }

    public struct Vector3 { public float x, y, z; }

    public struct Quaternion { public float x, y, z, w; }

    public class Object
    {
        public string name { get { throw new NotImplementedException(); } set { throw new NotImplementedException(); } }
    }

    public class Component : Object
    {
        public T GetComponentInChildren<T>() { throw new NotImplementedException(); }
    }

    public class Behaviour : Component
    {
        public bool enabled { get { throw new NotImplementedException(); } set { throw new NotImplementedException(); } }
    }

    public class MonoBehaviour : Behaviour { }

    public class ScriptableObject : Object { }

    public sealed class GUILayoutOption { }

    public static class GUILayout
    {
        public static bool Button(string text, params GUILayoutOption[] options) { throw new NotImplementedException(); }
    }

    public struct Rect { public Rect(float x, float y, float width, float height) { throw new NotImplementedException(); } }

    public static class GUI
    {
        public static void Label(Rect position, string text) { throw new NotImplementedException(); }
    }

    public static class Application
    {
        public static bool isPlaying { get { throw new NotImplementedException(); } }
    }

    public class Transform : Component
    {
        public Vector3 position { get { throw new NotImplementedException(); } }
        public Quaternion rotation { get { throw new NotImplementedException(); } }
    }

    public class Animator : Behaviour
    {
        public bool isHuman { get { throw new NotImplementedException(); } }
        public Transform GetBoneTransform(HumanBodyBones humanBoneId) { throw new NotImplementedException(); }
    }

    public class Mesh : Object
    {
        public int blendShapeCount { get { throw new NotImplementedException(); } }
        public string GetBlendShapeName(int shapeIndex) { throw new NotImplementedException(); }
    }

    public class Renderer : Component { }

    public class SkinnedMeshRenderer : Renderer
    {
        public Mesh sharedMesh { get { throw new NotImplementedException(); } }
        public void SetBlendShapeWeight(int index, float value) { throw new NotImplementedException(); }
    }

    public static class Debug
    {
        public static void LogError(object message, Object context) { throw new NotImplementedException(); }
        public static void LogWarning(object message, Object context) { throw new NotImplementedException(); }
    }

    public static class Time
    {
        public static double timeAsDouble { get { throw new NotImplementedException(); } }
    }

    [AttributeUsage(AttributeTargets.Class)]
    public sealed class AddComponentMenu : Attribute { public AddComponentMenu(string menuName) { } }

    [AttributeUsage(AttributeTargets.Class)]
    public sealed class DisallowMultipleComponent : Attribute { }

    [AttributeUsage(AttributeTargets.Class)]
    public sealed class DefaultExecutionOrder : Attribute { public DefaultExecutionOrder(int order) { } }

    public class PropertyAttribute : Attribute { }

    [AttributeUsage(AttributeTargets.Field)]
    public sealed class TooltipAttribute : PropertyAttribute { public TooltipAttribute(string tooltip) { } }

    [AttributeUsage(AttributeTargets.Field, AllowMultiple = true)]
    public sealed class HeaderAttribute : PropertyAttribute { public HeaderAttribute(string header) { } }

    [AttributeUsage(AttributeTargets.Field)]
    public sealed class RangeAttribute : PropertyAttribute { public RangeAttribute(float min, float max) { } }
}
