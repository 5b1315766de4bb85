// SafeHandles of libwinded's opaque handles: the runtime frees each exactly once (Dispose or the
// finalizer), never while a call is using it.  No UnityEngine here.
using System;
using Microsoft.Win32.SafeHandles;

namespace Winded
{
    /// <summary>A handle that may read a face model (winded.h: "destroy it after the character"):
    /// it holds a reference on the model's handle until it is freed.</summary>
    public abstract class ModelReaderHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        FaceModelHandle model;

        protected ModelReaderHandle(bool ownsHandle) : base(ownsHandle) { }

        protected abstract void Destroy(IntPtr h);

        protected sealed override bool ReleaseHandle()
        {
            Destroy(handle);
            if (model != null) model.DangerousRelease();
            return true;
        }

        internal delegate int Create<H>(IntPtr model, out H handle, byte[] err, UIntPtr errLen);

        /// <summary>create(model pointer or NULL, out handle, err, err_len), the model referenced
        /// for the handle's life; a failure throws WindedException with the library's message.</summary>
        internal static H Make<H>(WindedFaceModel faceModel, Create<H> create) where H : ModelReaderHandle
        {
            var err = new byte[Native.ERROR_LEN];
            bool added = false;
            IntPtr m = IntPtr.Zero;
            if (faceModel != null)
            {
                faceModel.Handle.DangerousAddRef(ref added);
                m = faceModel.Handle.DangerousGetHandle();
            }
            H h;
            int rc = create(m, out h, err, (UIntPtr)err.Length);
            if (rc != 0)
            {
                if (added) faceModel.Handle.DangerousRelease();
                WindedException.Throw(rc, Native.Text(err));
            }
            if (added) h.model = faceModel.Handle;
            return h;
        }
    }

    /// <summary>winded_character*.  A crowd's member is borrowed (ownsHandle false): its crowd frees it.</summary>
    public sealed class CharacterHandle : ModelReaderHandle
    {
        public CharacterHandle() : base(true) { }

        public CharacterHandle(IntPtr borrowed) : base(false) { SetHandle(borrowed); }

        protected override void Destroy(IntPtr h) { Native.winded_character_destroy(h); }
    }

    public sealed class CrowdHandle : SafeHandleZeroOrMinusOneIsInvalid
    {
        public CrowdHandle() : base(true) { }

        protected override bool ReleaseHandle() { Native.winded_crowd_destroy(handle); return true; }
    }

    public sealed class FaceHandle : ModelReaderHandle
    {
        public FaceHandle() : base(true) { }

        protected override void Destroy(IntPtr h) { Native.winded_face_destroy(h); }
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
