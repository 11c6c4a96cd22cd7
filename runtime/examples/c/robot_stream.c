/* A robot controller's loop: stream Unitree G1 joint angles at 50 Hz from a prompt, change
 * the prompt twice mid-stream, and check what a controller needs: every joint inside its
 * position and velocity limits, no jump at the changes (the largest joint-angle step there at
 * most the motion's own 95th-percentile step), and no allocation per chunk.
 *
 *     cargo build --release -p mofusion-runtime
 *     cc -O2 -Iruntime/include runtime/examples/c/robot_stream.c target/release/libmofusion.a \
 *        -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=posix_memalign,--wrap=aligned_alloc \
 *        -lpthread -ldl -lm -o target/robot_stream
 *     target/robot_stream models/bandai-text-int8.safetensors [steps] [trajectory.csv]
 */
#include "mofusion.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

#define OK(call)                                                                                   \
    do {                                                                                           \
        mofusion_status s_ = (call);                                                               \
        if (s_ != MOFUSION_OK) {                                                                   \
            fprintf(stderr, "FAIL %s:%d: %s: %s\n", __FILE__, __LINE__, #call, mofusion_last_error()); \
            exit(1);                                                                               \
        }                                                                                          \
    } while (0)
#define EXPECT(cond, ...)                                   \
    do {                                                    \
        if (!(cond)) {                                      \
            fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__); \
            fprintf(stderr, __VA_ARGS__);                   \
            fprintf(stderr, "\n");                          \
            exit(1);                                        \
        }                                                   \
    } while (0)

#include "count_allocations.h"
#define COUNTED(call)    \
    do {                 \
        counting = 1;    \
        OK(call);        \
        counting = 0;    \
    } while (0)

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s TEXT_MODEL [steps] [trajectory.csv]\n", argv[0]);
        return 2;
    }
    unsigned steps = argc > 2 ? (unsigned)atoi(argv[2]) : 20;
    mofusion_model *model = NULL;
    OK(mofusion_model_load(argv[1], NULL, &model));
    mofusion_model_info info;
    OK(mofusion_model_get_info(model, &info));

    /* 1 s chunks: the model's 120-frame windows overlapping by 90 */
    mofusion_context_params cp = mofusion_context_default_params();
    cp.overlap_frames = 90;
    cp.max_seconds = 15;
    mofusion_context *ctx = NULL;
    OK(mofusion_context_new(model, &cp, &ctx));
    size_t max_chunk = mofusion_context_max_chunk_frames(ctx);
    float *chunk = malloc(max_chunk * info.joints * 3 * sizeof(float));

    mofusion_robot *robot = NULL;
    OK(mofusion_robot_load(model, "g1", NULL, 50.0, max_chunk, &robot));
    size_t n = mofusion_robot_joints(robot), per = 7 + n;
    size_t room = mofusion_robot_max_frames(robot) * per;
    EXPECT(n == 29, "G1 has 29 joints, got %zu", n);
    mofusion_robot_joint joint;
    OK(mofusion_robot_get_joint(robot, 0, &joint));
    EXPECT(strcmp(joint.name, "left_hip_pitch_joint") == 0, "joint 0 is %s", joint.name);

    mofusion_request req;
    OK(mofusion_model_default_request(model, &req));
    req.steps = steps;
    req.condition = MOFUSION_CONDITION_PROMPT;
    req.prompt = "a person walks happily";
    req.frames = 120 + 11 * 30; /* 12 windows, 12 chunks (75 frames, 30 each, the last 75), 15 s */
    req.seed = 1;
    const char *prompts[2] = {"a person bows normally", "a person runs normally"};
    const int switch_at[2] = {4, 8}; /* after these chunks */

    size_t cap = (size_t)(req.frames / info.fps * 50 + 1) * per + room, frames = 0;
    double *traj = malloc(cap * sizeof(double));
    size_t switch_frame[2] = {0, 0};
    OK(mofusion_stream_begin(ctx, &req));
    long chunk_allocations = 0;
    double chunk_ms[64];
    int chunks = 0;
    for (int i = 0;; i++) {
        mofusion_chunk c;
        OK(mofusion_stream_next(ctx, chunk, max_chunk * info.joints * 3, &c));
        if (c.frames == 0) break;
        size_t got = 0;
        allocations = 0;
        double t0 = now_ms();
        COUNTED(mofusion_robot_retarget(robot, &c, chunk, c.frames * info.joints * 3, traj + frames * per, room, &got));
        if (chunks < 64) chunk_ms[chunks++] = now_ms() - t0;
        chunk_allocations += allocations;
        EXPECT(frames * per + room <= cap, "trajectory buffer");
        frames += got;
        for (int s = 0; s < 2; s++)
            if (i == switch_at[s]) {
                mofusion_request turn = req;
                turn.prompt = prompts[s];
                OK(mofusion_stream_change(ctx, &turn));
                switch_frame[s] = frames;
            }
    }
    EXPECT(chunk_allocations == 0, "%ld allocations inside mofusion_robot_retarget", chunk_allocations);

    /* limits, and each control frame's largest joint-angle step */
    double *step = calloc(frames, sizeof(double));
    size_t outside = 0, too_fast = 0;
    for (size_t j = 0; j < n; j++) {
        OK(mofusion_robot_get_joint(robot, j, &joint));
        for (size_t f = 0; f < frames; f++) {
            double q = traj[f * per + 7 + j];
            outside += q < joint.lower || q > joint.upper;
            if (f > 0) {
                double d = fabs(q - traj[(f - 1) * per + 7 + j]);
                too_fast += d > joint.velocity / 50.0;
                if (d > step[f]) step[f] = d;
            }
        }
    }
    /* a change is judged by the largest step in the SPAN control frames after it, against the
       same figure for every span of the motion: the 95th percentile of the largest step in
       SPAN consecutive frames (a single frame's 95th percentile would be beaten, with no jump
       at all, by the largest of 10 frames four times in ten) */
    enum { SPAN = 10 };
    size_t spans = frames - SPAN;
    double *sorted = malloc(spans * sizeof(double));
    for (size_t f = 1; f <= spans; f++) {
        sorted[f - 1] = 0;
        for (size_t g = f; g < f + SPAN; g++)
            if (step[g] > sorted[f - 1]) sorted[f - 1] = step[g];
    }
    qsort(sorted, spans, sizeof(double), by_value);
    double p95 = sorted[(size_t)(0.95 * (spans - 1))];
    double at_switch[2] = {0, 0};
    for (int s = 0; s < 2; s++)
        for (size_t f = switch_frame[s]; f < switch_frame[s] + SPAN && f < frames; f++)
            if (step[f] > at_switch[s]) at_switch[s] = step[f];
    printf("G1 at 50 Hz: %zu control frames of %zu joints from %u motion frames; 0 allocations per chunk\n", frames,
           n, req.frames);
    qsort(chunk_ms, chunks, sizeof(double), by_value);
    printf("retargeting a chunk: median %.2f ms, slowest %.2f ms\n", chunk_ms[chunks / 2],
           chunk_ms[chunks - 1]);
    printf("joint-frames outside position limits %zu, over velocity limits %zu\n", outside, too_fast);
    printf("largest joint-angle step in %d control frames: p95 of the motion %.4f rad; after the changes %.4f "
           "and %.4f rad\n", SPAN, p95, at_switch[0], at_switch[1]);
    EXPECT(outside == 0 && too_fast == 0, "limits");
    EXPECT(at_switch[0] <= p95 && at_switch[1] <= p95, "a jump at a change of prompt");

    if (argc > 3) {
        FILE *csv = fopen(argv[3], "w");
        if (!csv) { perror(argv[3]); return 1; }
        fprintf(csv, "time_s,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz");
        for (size_t j = 0; j < n; j++) {
            OK(mofusion_robot_get_joint(robot, j, &joint));
            fprintf(csv, ",%s", joint.name);
        }
        fprintf(csv, "\n");
        for (size_t f = 0; f < frames; f++) {
            fprintf(csv, "%.4f", f / 50.0);
            for (size_t k = 0; k < per; k++) fprintf(csv, ",%.6f", traj[f * per + k]);
            fprintf(csv, "\n");
        }
        fclose(csv);
    }

    /* a new stream on the same robot after a reset; an out-of-order chunk is refused */
    OK(mofusion_robot_reset(robot));
    mofusion_chunk late = {30, 30, false};
    size_t got = 0;
    EXPECT(mofusion_robot_retarget(robot, &late, chunk, 30 * info.joints * 3, traj, room, &got) ==
               MOFUSION_ERROR_INVALID_ARGUMENT,
           "a chunk out of order was accepted");
    EXPECT(strstr(mofusion_last_error(), "chunks come in order") != NULL, "%s", mofusion_last_error());
    EXPECT(mofusion_robot_load(model, "no-such.urdf", NULL, 50.0, max_chunk, &(mofusion_robot *){NULL}) ==
               MOFUSION_ERROR_IO,
           "a missing robot file");

    free(sorted); free(step); free(traj); free(chunk);
    mofusion_robot_free(robot);
    mofusion_context_free(ctx);
    mofusion_model_free(model);
    printf("robot_stream: all checks passed\n");
    return 0;
}
