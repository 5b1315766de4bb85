/* libwinded: winded's live pipeline (what `winded live` computes per frame) as a C11 library.
 *
 *   pose of the host's humanoid bones -> body (de Leva segments, loads) -> causal mechanics
 *   (Butterworth on a 120 Hz clock, segment energies, power, work) -> physiology step (improved
 *   or paper heart model, VO2, respiration, EPOC, fatigue; a measured HR or NHR target from the
 *   host) -> rules engine (or a learned RBF-SVR face model) -> outlier filter, rate limit,
 *   expressiveness -> seeded events -> ARKit-52 weights (FACS and custom tables on request).
 *
 * The Python package (src/winded/live/engine.py, StreamingPipeline) is the reference; the
 * conformance test (tests/test_runtime_conformance.py) holds every output within 1e-6.
 * Units: metres, seconds, kg; Y up, right-handed (winded's space: x left, z forward for a
 * character facing the viewer); quaternions scalar-last (x, y, z, w).  docs/runtime.md.
 *
 * Handles are opaque; nothing is allocated, locked or written to a file after create.  One
 * handle is used by one thread at a time; different handles are independent (no global state).
 * Every function returns WINDED_OK (0) or an error code; winded_character_error() gives the
 * message of the handle's last error.  Bad input never aborts. */
#ifndef WINDED_H
#define WINDED_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(_WIN32) && defined(WINDED_BUILD_SHARED)
#define WINDED_API __declspec(dllexport)
#elif defined(__GNUC__)
#define WINDED_API __attribute__((visibility("default")))
#else
#define WINDED_API
#endif

#define WINDED_VERSION_MAJOR 1
#define WINDED_VERSION_MINOR 1
#define WINDED_N_BONES 55      /* Unity HumanBodyBones (winded's canonical bones) */
#define WINDED_N_COMPONENTS 4  /* mouth_stretch, mouth_open, eye_squint, brows */
#define WINDED_N_ARKIT 52      /* ARKit blend shapes in Apple's order */
#define WINDED_N_FACS 17       /* action units, winded_facs_name() */
#define WINDED_ERROR_LEN 256

enum winded_status {
    WINDED_OK = 0,
    WINDED_ERR_ARGUMENT = 1, /* a NULL pointer, a size or an option out of range */
    WINDED_ERR_INPUT = 2,    /* a frame that cannot be used (time not increasing, NaN pose) */
    WINDED_ERR_FORMAT = 3,   /* a model or mapping buffer that is not valid */
    WINDED_ERR_STATE = 4     /* a call out of order (idle before the first frame) */
};

enum winded_sex { WINDED_SEX_UNSPECIFIED = 0, WINDED_SEX_FEMALE = 1, WINDED_SEX_MALE = 2 };
enum winded_heart_model { WINDED_HEART_IMPROVED = 0, WINDED_HEART_PAPER = 1 };
enum winded_pose_mode {
    WINDED_POSE_LOCAL = 0, /* frames carry local rotations (and optionally local positions) over the rest pose */
    WINDED_POSE_WORLD = 1  /* frames carry world positions (and optionally world rotations) */
};

/* Every option of `winded live` / the character file.  NaN (or 0 for the flags) = default. */
typedef struct winded_options {
    double age_years;          /* 10-100, default 30 */
    int sex;                   /* enum winded_sex */
    double height_m;           /* 1.0-2.5; used to rescale the motion only if height_given */
    int height_given;
    double mass_kg;            /* 20-300, default 70 */
    double training_level;     /* Firstbeat activity class 0-10, default 5 */
    double hr_rest_bpm;        /* NaN: NetFit chart */
    double hr_max_bpm;         /* NaN: Tanaka 2001 */
    double vo2max_ml_kg_min;   /* NaN: Jackson 1990 */
    double expressiveness[4];  /* 0-5 each, default 1 */
    double load_left_kg, load_right_kg, load_back_kg; /* 0-200 each */
    int heart_model;           /* enum winded_heart_model */
    uint64_t seed;             /* events' random stream */
    double gap_s;              /* stream pause that counts as a gap, default 0.5 s */
} winded_options;

/* One output frame. */
typedef struct winded_frame {
    double t_s;
    double components[WINDED_N_COMPONENTS]; /* 0..1 (brows -1..1, + lowered) */
    double arkit[WINDED_N_ARKIT];           /* 0..1, winded_arkit_name(i) */
    double breath_puff, gulp, breath_cycle; /* event pulses 0..1; the breathing cycle 0..1 */
    double nhr, hr_bpm, vo2_ml_kg_min, respiration_rate_bpm, fatigue, epoc_ml_kg, energy_kcal;
    double power_w_per_kg, power_w, work_j;
    int at_rest;       /* computed during a gap */
    int fired;         /* bit 0: a breath puff started this frame, bit 1: a gulp */
} winded_frame;

typedef struct winded_info {
    int n_bones, n_segments;
    double stature_estimate_m, scale, body_mass_kg, displaced_mass_kg;
    long frames, gaps, rejected_frames;
    int in_gap;       /* idle() moved the clock on since the last frame */
    double t_last_s;  /* time of the last frame or idle step (NaN before the first) */
    size_t bytes;     /* memory of the handle */
} winded_info;

typedef struct winded_character winded_character;
typedef struct winded_crowd winded_crowd;
typedef struct winded_face_model winded_face_model;
typedef struct winded_mapping winded_mapping;

WINDED_API const char *winded_version(void);
/* sizeof the mechanics' real type: 8 (double, the reference's), 4 in a WINDED_FLOAT32 build
 * (docs/runtime.md "float32 build" states its bound). */
WINDED_API int winded_real_bytes(void);
/* Bones: id 0..54, Unity's HumanBodyBones names in an order where parents come first (Hips = 0);
 * not the enum's values (engines/unity: WindedBones.ToUnity maps them).  Name lookup is
 * case-insensitive ("LeftUpperArm" or "leftUpperArm"); -1 if unknown. */
WINDED_API const char *winded_bone_name(int id);
WINDED_API int winded_bone_id(const char *name);
WINDED_API int winded_bone_parent(int id);
WINDED_API const char *winded_arkit_name(int i);
WINDED_API const char *winded_facs_name(int i);

WINDED_API void winded_options_init(winded_options *opts);

/* Create a character for one streamed skeleton.
 * bones (n_bones ids, strictly increasing, bones[0] = Hips): which of the host's joints are
 * which; frames give their values in this order.
 * rest_m (n_bones x 3): POSE_LOCAL: each bone's local offset from its nearest present parent
 * (the hips' is its height), rotations then relative to that T-pose; POSE_WORLD: the world
 * positions of the rest pose (the first frame).  model: NULL for the rules engine, else a
 * learned face model (kept by reference; destroy it after the character).
 * err (may be NULL, err_len bytes): the message when creation fails. */
WINDED_API int winded_character_create(const winded_options *opts, int n_bones, const int *bones,
                                       const double *rest_m, int mode, const winded_face_model *model,
                                       winded_character **out, char *err, size_t err_len);
WINDED_API void winded_character_destroy(winded_character *ch);
WINDED_API const char *winded_character_error(const winded_character *ch);
WINDED_API int winded_character_info(const winded_character *ch, winded_info *info);

/* gap: -1 = decided by the time since the previous frame (> gap_s), 0 = no gap, 1 = the
 * stream paused before this frame. */
/* POSE_LOCAL: local_pos (n x 3, may be NULL = rest offsets; rows with NaN = rest offset),
 * local_rot (n x 4, rows with NaN hold the last rotation), root_pos (3) / root_rot (4) the
 * model root that carries the hips (may be NULL = identity). */
WINDED_API int winded_character_push_local(winded_character *ch, const double *local_pos, const double *local_rot,
                                           const double *root_pos, const double *root_rot, double t_s, int gap,
                                           winded_frame *out);
/* POSE_WORLD: world positions (n x 3); rotations (n x 4, may be NULL or rows of NaN: the swing
 * of each bone's direction to its first child since the rest pose). */
WINDED_API int winded_character_push_world(winded_character *ch, const double *pos, const double *rot, double t_s,
                                           int gap, winded_frame *out);
/* No frame: advance to t_s at rest (the body recovers); the host calls it while the stream is silent. */
WINDED_API int winded_character_idle(winded_character *ch, double t_s, winded_frame *out);
/* World positions (n_bones x 3, m, after the height rescale) of the last pushed pose. */
WINDED_API int winded_character_joints(const winded_character *ch, double *out, int n_out);
/* Run-time changes, between frames. */
WINDED_API int winded_character_set_expressiveness(winded_character *ch, const double expressiveness[4]);
/* Loads picked up or dropped (kg): the body's load segments are rebuilt, the mechanics filter
 * restarts at the next frame (that frame's power is 0, as after a gap, without the rest);
 * physiology and face carry on, the face with the new displaced mass. */
WINDED_API int winded_character_set_loads(winded_character *ch, double left_kg, double right_kg, double back_kg);
/* A measured heart rate (e.g. a wearable), bpm: replaces the model's NHR from the next step on
 * (VO2, breathing, EPOC and fatigue follow from it); NaN = back to the model. */
WINDED_API int winded_character_set_measured_hr(winded_character *ch, double hr_bpm);
/* An NHR target (artist keyframe, 0..1) that pulls the model with time constant tau_s
 * (winded.physiology.Steer); NaN = none. */
WINDED_API int winded_character_set_nhr_target(winded_character *ch, double nhr, double tau_s);

/* A crowd: n characters on one skeleton layout, stepped by one call.  opts: n options. */
WINDED_API int winded_crowd_create(int n, const winded_options *opts, int n_bones, const int *bones,
                                   const double *rest_m, int mode, winded_crowd **out, char *err, size_t err_len);
WINDED_API void winded_crowd_destroy(winded_crowd *crowd);
WINDED_API const char *winded_crowd_error(const winded_crowd *crowd);
/* pos (n x n_bones x 3), rot (n x n_bones x 4 or NULL) world poses; out: n frames.  The members'
 * mechanics run 8 at a time in SIMD lanes; each member's results are those of its own character.
 * A bad member's frame returns its error (winded_crowd_error); the blocks of 8 members before its
 * own were stepped, its own and the later ones not. */
WINDED_API int winded_crowd_push_world(winded_crowd *crowd, const double *pos, const double *rot, double t_s,
                                       winded_frame *out);
/* API 1.2: the same frame with the poses transposed (structure of arrays, as SIMD and ECS hosts
 * often keep them): value c of bone j of member i at pos[(3 j + c) n + i] and rot[(4 j + c) n + i]
 * (in C: double pos[n_bones][3][n], rot[n_bones][4][n]).  rot is required and complete (no NaN
 * rows; winded_crowd_push_world derives missing rotations).  The results are those of
 * winded_crowd_push_world on the same frame, bit for bit.  Every value and every member's time
 * are checked before any member is stepped: on an error none is. */
WINDED_API int winded_crowd_push_world_soa(winded_crowd *crowd, const double *pos, const double *rot, double t_s,
                                           winded_frame *out);
WINDED_API winded_character *winded_crowd_member(winded_crowd *crowd, int i);

/* The stages alone, for hosts that compute effort themselves and for the conformance tests.
 * Face (winded.expression.StreamingExpression): per frame the mechanics (power W, power by
 * region W: head, trunk, arms, legs; work over the last second J) and physiology (NHR 0..1,
 * respiration breaths/min, EPOC ml/kg) -> components, events, breathing cycle, ARKit in `out`
 * (its physiology fields are left as given).  dt_s: time since the previous frame (0-60 s). */
typedef struct winded_face winded_face;
WINDED_API int winded_face_create(const winded_options *opts, double body_mass_kg, double displaced_mass_kg,
                                  double dt_nominal_s, const winded_face_model *model, winded_face **out, char *err,
                                  size_t err_len);
WINDED_API void winded_face_destroy(winded_face *face);
WINDED_API const char *winded_face_error(const winded_face *face);
WINDED_API int winded_face_push(winded_face *face, double power_w, const double power_w_by_region[4], double work_j,
                                double nhr, double respiration_rate_bpm, double epoc_ml_kg, double dt_s,
                                winded_frame *out);
/* Heart (winded.physiology.step and frame): advance by dt_s (> 0) under power held over the
 * step (W/kg); nhr_observed NaN = the model, else a measured NHR (steer_gain NaN) or a target
 * pulled by steer_gain (0..1).  Fills the physiology fields of `out`. */
typedef struct winded_heart winded_heart;
WINDED_API int winded_heart_create(const winded_options *opts, winded_heart **out, char *err, size_t err_len);
WINDED_API void winded_heart_destroy(winded_heart *heart);
WINDED_API const char *winded_heart_error(const winded_heart *heart);
WINDED_API int winded_heart_step(winded_heart *heart, double power_w_per_kg, double dt_s, double nhr_observed,
                                 double steer_gain, winded_frame *out);

/* Learned face model: the flat format written by winded.native.write_face_model
 * (docs/runtime.md, "Face model format"); the bytes are copied. */
WINDED_API int winded_face_model_load(const void *data, size_t size, winded_face_model **out, char *err,
                                      size_t err_len);
WINDED_API void winded_face_model_destroy(winded_face_model *model);
/* features: work_j, power_w, nhr, epoc_ml_kg -> 4 components, unclipped. */
WINDED_API int winded_face_model_predict(const winded_face_model *model, const double features[4], double out[4]);

/* FACS intensities of a frame (WINDED_N_FACS values, winded_facs_name order). */
WINDED_API int winded_facs(const winded_frame *frame, double *out, int n_out);
/* Custom mapping: sources (0 mouth_stretch, 1 mouth_open, 2 eye_squint, 3 brows, 4 brows_down,
 * 5 brows_up, 6 breath_puff, 7 gulp, 8 breath_cycle) -> target columns 0..n_targets-1 with
 * weights; contributions add, are clipped to 0..1 and multiplied by scale.  The text format is
 * winded's mapping JSON (winded.retarget); winded.native.mapping_table flattens it. */
WINDED_API int winded_mapping_create(int n_entries, const int *source, const int *target, const double *weight,
                                     int n_targets, double scale, winded_mapping **out, char *err, size_t err_len);
WINDED_API void winded_mapping_destroy(winded_mapping *map);
WINDED_API int winded_mapping_apply(const winded_mapping *map, const winded_frame *frame, double *out, int n_out);

#ifdef __cplusplus
}
#endif
#endif
