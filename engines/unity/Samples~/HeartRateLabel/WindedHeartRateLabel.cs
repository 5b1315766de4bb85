// Sample: the heart rate, NHR and breathing of a WindedFace, as a label in the game view.
// Add it next to WindedFace.  (Compiled by the tests against the UnityEngine stub; not run.)
using UnityEngine;
using Winded;

public sealed class WindedHeartRateLabel : MonoBehaviour
{
    public WindedFace face;

    void OnGUI()
    {
        if (face == null) face = GetComponentInChildren<WindedFace>();
        if (face == null) return;
        WindedFrame f = face.Frame;
        GUI.Label(new Rect(10, 10, 400, 22), "HR " + f.hr_bpm.ToString("F0") + " bpm   NHR " + f.nhr.ToString("F2") +
                                              "   breathing " + f.respiration_rate_bpm.ToString("F0") + " /min");
    }
}
