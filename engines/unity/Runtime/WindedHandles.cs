// SafeHandles of libwinded's opaque handles: the runtime frees each exactly once (Dispose or the
// finalizer), never while a call is using it.  No UnityEngine here.
using System;
using Microsoft.Win32.SafeHandles;

namespace Winded
{
    /// <summary>winded_character*.  A crowd's member is borrowed (ownsHandle false): its crowd frees it.</summary>
    public sealed class CharacterHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        // a face model the character reads (winded.h: "destroy it after the character")
        internal FaceModelHandle Model;
        internal bool ModelRef;

        public CharacterHandle() : base(true) { }

        public CharacterHandle(IntPtr borrowed) : base(false) { SetHandle(borrowed); }

        protected override bool ReleaseHandle()
        {
            Native.winded_character_destroy(handle);
            if (ModelRef) Model.DangerousRelease();
            return true;
        }
    }

    public sealed class CrowdHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        public CrowdHandle() : base(true) { }

        protected override bool ReleaseHandle() { Native.winded_crowd_destroy(handle); return true; }
    }

    public sealed class FaceHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        internal FaceModelHandle Model;
        internal bool ModelRef;

        public FaceHandle() : base(true) { }

        protected override bool ReleaseHandle()
        {
            Native.winded_face_destroy(handle);
            if (ModelRef) Model.DangerousRelease();
            return true;
        }
    }

    public sealed class HeartHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        public HeartHandle() : base(true) { }

        protected override bool ReleaseHandle() { Native.winded_heart_destroy(handle); return true; }
    }

    public sealed class FaceModelHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        public FaceModelHandle() : base(true) { }

        protected override bool ReleaseHandle() { Native.winded_face_model_destroy(handle); return true; }
    }

    public sealed class MappingHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        public MappingHandle() : base(true) { }

        protected override bool ReleaseHandle() { Native.winded_mapping_destroy(handle); return true; }
    }
}
