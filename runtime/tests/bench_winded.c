#define _POSIX_C_SOURCE 199309L
/* bench_winded POSES FRAMES [--soa] [--varied] N...: per-frame cost of libwinded on a clip's world
 * poses (the text poses of runtime/examples/bvh_character.c), crowds of N members (each member
 * starts at its own offset in the clip; N = 1: one character); --soa: the poses handed over
 * transposed (winded_crowd_push_world_soa); --varied: every member a body of its own (mass 55-95 kg,
 * the three sexes, age 20-60, training level 1-9: no two consecutive blocks share geometry),
 * else one body (the same options but the seed).  Prints one JSON object per line; bench/runtime.py runs it (and
 * under callgrind for instruction counts). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "winded.h"

#if defined(_WIN32)
/* Windows (mingw-w64, MSVC): the performance counter; the thread's user and kernel time */
#include <windows.h>
static double now(void)
{
    LARGE_INTEGER c, f;
    QueryPerformanceCounter(&c);
    QueryPerformanceFrequency(&f);
    return (double)c.QuadPart / (double)f.QuadPart;
}
static double cpu_now(void)
{
    FILETIME created, ended, kernel, user;
    GetThreadTimes(GetCurrentThread(), &created, &ended, &kernel, &user);
    unsigned long long k = ((unsigned long long)kernel.dwHighDateTime << 32) | kernel.dwLowDateTime,
                       u = ((unsigned long long)user.dwHighDateTime << 32) | user.dwLowDateTime;
    return 1e-7 * (double)(k + u); /* 100 ns units */
}
#else
static double clock_s(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
static double now(void) { return clock_s(CLOCK_MONOTONIC); }
/* the time this thread ran: on a shared machine the wall time also counts other processes' turns */
static double cpu_now(void) { return clock_s(CLOCK_THREAD_CPUTIME_ID); }
#endif

/* the N members' poses of frame k, each member at its own point of the looped clip (soa: value c
 * of bone j of member i at [(3 j + c) N + i]) */
static void fill_poses(long k, int N, int n, int frames, int soa, const double *pos, const double *rot, double *P,
                       double *R)
{
    for (int i = 0; i < N; i++) {
        int fk = (int)((k + i * 7) % frames);
        if (soa) {
            for (int r = 0; r < 3 * n; r++) P[(size_t)r * N + i] = pos[3 * n * fk + r];
            for (int r = 0; r < 4 * n; r++) R[(size_t)r * N + i] = rot[4 * n * fk + r];
        } else {
            memcpy(P + 3 * n * i, pos + 3 * n * fk, sizeof(double) * 3 * n);
            memcpy(R + 4 * n * i, rot + 4 * n * fk, sizeof(double) * 4 * n);
        }
    }
}

int main(int argc, char **argv)
{
    int n, frames, ids[WINDED_N_BONES];
    double fps;
    char name[64], err[WINDED_ERROR_LEN];
    FILE *f = argc > 2 ? fopen(argv[1], "r") : NULL;
    if (!f || fscanf(f, "winded-poses 1 %d %d %lf", &n, &frames, &fps) != 3 || n < 1 || n > WINDED_N_BONES) return 2;
    for (int i = 0; i < n; i++) if (fscanf(f, "%63s", name) != 1 || (ids[i] = winded_bone_id(name)) < 0) return 2;
    double *pos = malloc(sizeof(double) * 3 * n * frames), *rot = malloc(sizeof(double) * 4 * n * frames);
    for (int k = 0; k < frames; k++)
        for (int i = 0; i < 7 * n; i++)
            if (fscanf(f, "%lf", i < 3 * n ? &pos[3 * n * k + i] : &rot[4 * n * k + i - 3 * n]) != 1) return 2;
    fclose(f);
    long steps = atol(argv[2]);
    int a = 3, soa = 0, varied = 0;
    for (; a < argc && argv[a][0] == '-'; a++) {
        if (strcmp(argv[a], "--soa") == 0) soa = 1;
        else if (strcmp(argv[a], "--varied") == 0) varied = 1;
        else return 2;
    }
    winded_options o;
    winded_options_init(&o);
    for (; a < argc; a++) {
        int N = atoi(argv[a]);
        winded_options *opts = malloc(sizeof *opts * N);
        for (int i = 0; i < N; i++) {
            opts[i] = o;
            opts[i].seed = (uint64_t)i;
            if (varied) { /* a low-discrepancy walk over the ranges (golden-ratio steps) */
                double u = (double)i * 0.6180339887498949;
                u -= (double)(long)u;
                opts[i].mass_kg = 55.0 + 40.0 * u;
                opts[i].sex = i % 3;
                opts[i].age_years = 20.0 + (double)(i * 7 % 41);
                opts[i].training_level = 1.0 + (double)(i % 9);
            }
        }
        winded_crowd *c = NULL;
        if (winded_crowd_create(N, opts, n, ids, pos, WINDED_POSE_WORLD, &c, err, sizeof err)) { fprintf(stderr, "%s\n", err); return 2; }
        long member_frames = steps / N > 5 ? steps / N : 5, warm = 3; /* the first frames set up the filter (not timed; printed for callgrind per frame) */
        /* Small crowds: every frame's poses laid out before the clock starts, and one pair of clock
         * reads around the whole timed loop (a read of the thread's CPU clock is a system call
         * on some VMs: ~1.0 us on the 2-core EPYC VM of docs/runtime.md, printed as
         * cpu_clock_read_us; per frame it doubled a character alone's figure).  Up to 4 MB of
         * poses (the 22-bone clip's 86 frames: up to ~35 members) stay in the caches as a host's
         * freshly written poses would; larger crowds: the poses copied in per frame outside the
         * timed push, the clock read around each push (its cost divided by N). */
        const size_t pose_doubles = (size_t)7 * n * N;
        const int whole_loop = pose_doubles * (size_t)frames * sizeof(double) <= ((size_t)4 << 20);
        const int cycle = whole_loop ? frames : 1;
        double *P = malloc(sizeof(double) * 3 * n * N * (size_t)cycle), *R = malloc(sizeof(double) * 4 * n * N * (size_t)cycle);
        winded_frame *out = malloc(sizeof *out * N);
        double t0 = 0, t_work = 0, c0 = 0, c_work = 0;
        if (whole_loop)
            for (long k = 0; k < cycle; k++)
                fill_poses(k, N, n, frames, soa, pos, rot, P + (size_t)3 * n * N * (size_t)k, R + (size_t)4 * n * N * (size_t)k);
        for (long k = 0; k < member_frames + warm; k++) {
            double *Pk = P + (size_t)3 * n * N * (size_t)(k % cycle), *Rk = R + (size_t)4 * n * N * (size_t)(k % cycle);
            if (!whole_loop) fill_poses(k, N, n, frames, soa, pos, rot, Pk, Rk);
            if (k == warm || (!whole_loop && k > warm)) {
                t0 = now();
                c0 = cpu_now();
            }
            if ((soa ? winded_crowd_push_world_soa : winded_crowd_push_world)(c, Pk, Rk, k / fps, out)) {
                fprintf(stderr, "%s\n", winded_crowd_error(c));
                return 2;
            }
            if (k >= warm && (!whole_loop || k == member_frames + warm - 1)) {
                c_work += cpu_now() - c0;
                t_work += now() - t0;
            }
        }
        /* what one read of the CPU clock costs here (printed: it is in the per-push figures) */
        double r0 = now();
        for (int i = 0; i < 1000; i++) (void)cpu_now();
        double clock_read_us = 1e3 * (now() - r0);
        winded_info info;
        winded_character_info(winded_crowd_member(c, 0), &info);
        printf("{\"members\": %d, \"layout\": \"%s\", \"bodies\": \"%s\", \"frames_per_member\": %ld, \"seconds\": %.6f, \"us_per_character_frame\": %.4f, "
               "\"character_frames_per_s\": %.1f, \"cpu_us_per_character_frame\": %.4f, "
               "\"character_frames_per_cpu_s\": %.1f, \"bytes_per_character\": %zu, \"last_hr_bpm\": %.4f, "
               "\"warm_frames\": %ld, \"timing\": \"%s\", \"cpu_clock_read_us\": %.3f}\n",
               N, soa ? "soa" : "aos", varied ? "varied" : "one", member_frames, t_work, 1e6 * t_work / ((double)member_frames * N),
               (double)member_frames * N / t_work, 1e6 * c_work / ((double)member_frames * N),
               (double)member_frames * N / c_work, info.bytes, out[N - 1].hr_bpm, warm,
               whole_loop ? "whole loop" : "each push", clock_read_us);
        fflush(stdout);
        winded_crowd_destroy(c);
        free(P); free(R); free(out); free(opts);
    }
    free(pos); free(rot);
    return 0;
}
