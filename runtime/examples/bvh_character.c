/* Drive one libwinded character from a BVH clip: `bvh_character CLIP.poses`, the clip's
 * humanoid bones as world poses (python3 -m winded.native poses CLIP.bvh -o CLIP.poses writes
 * them: a header line, the Unity bone names, then one line per frame of positions xyz and
 * rotations xyzw); `bvh_character CLIP.poses 20` loops it 20 times.  Prints the face and the
 * heart once a second. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "winded.h"

int main(int argc, char **argv)
{
    int n, frames, ids[WINDED_N_BONES], loops = argc > 2 ? atoi(argv[2]) : 1;
    double fps, pos[WINDED_N_BONES * 3], rot[WINDED_N_BONES * 4], rest[WINDED_N_BONES * 3];
    char name[64], err[WINDED_ERROR_LEN];
    FILE *f = argc > 1 ? fopen(argv[1], "r") : NULL;
    if (!f || fscanf(f, "winded-poses 1 %d %d %lf", &n, &frames, &fps) != 3 || n < 1 || n > WINDED_N_BONES) return 2;
    for (int i = 0; i < n; i++) if (fscanf(f, "%63s", name) != 1 || (ids[i] = winded_bone_id(name)) < 0) return 2;
    long body = ftell(f);
    winded_options o;
    winded_options_init(&o); /* every option of winded live: age, sex, mass, loads, heart model, seed... */
    o.mass_kg = 80;
    o.load_back_kg = 10;
    winded_character *ch = NULL;
    winded_frame out;
    for (int k = 0; k < frames * loops; k++) {
        if (k % frames == 0) fseek(f, body, SEEK_SET); /* loop the clip */
        for (int i = 0; i < 7 * n; i++) if (fscanf(f, "%lf", i < 3 * n ? &pos[i] : &rot[i - 3 * n]) != 1) return 2;
        if (!ch) { memcpy(rest, pos, sizeof pos);  /* the first frame is the rest pose */
            if (winded_character_create(&o, n, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err)) { fprintf(stderr, "%s\n", err); return 2; } }
        if (winded_character_push_world(ch, pos, rot, k / fps, -1, &out)) { fprintf(stderr, "%s\n", winded_character_error(ch)); return 2; }
        if (k % (int)fps == 0 || k == frames * loops - 1)
            printf("t %.3f s  power %.2f W/kg  HR %.1f bpm  NHR %.4f  jawOpen %.4f  mouthStretchLeft %.4f\n", out.t_s,
                   out.power_w_per_kg, out.hr_bpm, out.nhr, out.arkit[17], out.arkit[29]);
    }
    winded_character_destroy(ch);
    fclose(f);
    return 0;
}
