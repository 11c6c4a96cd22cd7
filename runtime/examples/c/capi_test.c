/* The C API's contract, from C: every failure a status and a message (null pointers, a short
 * buffer naming the size needed, a request longer than the context, NaN, unknown names, a
 * stream chunk with no stream, bad model files), bit-identical results (same seed; a stream
 * against a whole generation; two threads sharing one model), and no allocation inside
 * mofusion_generate or a stream chunk (counted by wrapping malloc & co. at link time).
 *
 *     cc -O1 -g -Iruntime/include runtime/examples/c/capi_test.c target/release/libmofusion.a \
 *        -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=posix_memalign,--wrap=aligned_alloc \
 *        -lpthread -ldl -lm -o target/capi_test
 *     target/capi_test models/bandai-text-int8.safetensors models/bandai-audio-int8.safetensors [STEPS]
 *
 * Built with -DNO_COUNT (no wrapping) for AddressSanitizer.
 */
#include "mofusion.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures = 0;
#define EXPECT(cond, ...)                                     \
    do {                                                      \
        if (!(cond)) {                                        \
            fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__); \
            fprintf(stderr, __VA_ARGS__);                     \
            fprintf(stderr, "\n");                            \
            failures++;                                       \
        }                                                     \
    } while (0)

/* `call` returns `status` and the last error contains `text` */
#define EXPECT_STATUS(call, status, text)                                                         \
    do {                                                                                          \
        mofusion_status s_ = (call);                                                              \
        const char *e_ = mofusion_last_error();                                                   \
        EXPECT(s_ == (status), "%s: got %s (%s)", #call, mofusion_status_string(s_), e_ ? e_ : "no message"); \
        EXPECT(e_ && strstr(e_, (text)), "%s: message \"%s\" lacks \"%s\"", #call, e_ ? e_ : "", (text)); \
    } while (0)

#define OK(call)                                                                               \
    do {                                                                                       \
        mofusion_status s_ = (call);                                                           \
        if (s_ != MOFUSION_OK) {                                                               \
            fprintf(stderr, "FAIL %s:%d: %s: %s\n", __FILE__, __LINE__, #call, mofusion_last_error()); \
            exit(1);                                                                           \
        }                                                                                      \
    } while (0)

#include "count_allocations.h"
#ifndef NO_COUNT
#define COUNT(what, call)                                                  \
    do {                                                                   \
        allocations = 0;                                                   \
        counting = 1;                                                      \
        mofusion_status s_ = (call);                                       \
        counting = 0;                                                      \
        EXPECT(s_ == MOFUSION_OK, "%s: %s", what, mofusion_last_error());  \
        EXPECT(allocations == 0, "%s: %ld allocations", what, allocations); \
        printf("allocations inside %s: %ld\n", what, allocations);         \
    } while (0)
#else
#define COUNT(what, call) OK(call)
#endif

struct job {
    mofusion_model *model;
    mofusion_request req;
    float *out;
    size_t len;
    mofusion_status status;
};

static void *run(void *p) {
    struct job *j = p;
    mofusion_context_params cp = mofusion_context_default_params();
    cp.threads = 1;
    mofusion_context *ctx = NULL;
    j->status = mofusion_context_new(j->model, &cp, &ctx);
    if (j->status == MOFUSION_OK) j->status = mofusion_generate(ctx, &j->req, j->out, j->len, NULL);
    mofusion_context_free(ctx);
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 3 && argc != 4) {
        fprintf(stderr, "usage: %s TEXT_MODEL AUDIO_MODEL [STEPS]\n", argv[0]);
        return 2;
    }
    /* DDIM steps of the generations (fewer under valgrind) */
    unsigned steps = argc == 4 ? (unsigned)atoi(argv[3]) : 10;
    EXPECT(strcmp(mofusion_version(), "0.1.0") == 0, "version %s", mofusion_version());
    EXPECT(strcmp(mofusion_status_string(MOFUSION_ERROR_BUFFER_TOO_SMALL), "buffer too small") == 0, "status string");

    /* loading */
    mofusion_model *m = (mofusion_model *)1;
    EXPECT_STATUS(mofusion_model_load(NULL, NULL, &m), MOFUSION_ERROR_NULL_POINTER, "`path` is NULL");
    EXPECT(m == NULL, "out not cleared");
    EXPECT_STATUS(mofusion_model_load(argv[1], NULL, NULL), MOFUSION_ERROR_NULL_POINTER, "`out` is NULL");
    EXPECT_STATUS(mofusion_model_load("/nonexistent/m.safetensors", NULL, &m), MOFUSION_ERROR_IO,
                  "/nonexistent/m.safetensors");
    FILE *f = fopen(argv[1], "rb");
    if (!f) { perror(argv[1]); return 1; }
    fseek(f, 0, SEEK_END);
    size_t size = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *bytes = malloc(size);
    if (fread(bytes, 1, size, f) != size) { perror("read"); return 1; }
    fclose(f);
    EXPECT_STATUS(mofusion_model_load_from_memory(bytes, 1000, NULL, &m), MOFUSION_ERROR_MODEL, "safetensors");
    EXPECT_STATUS(mofusion_model_load_from_memory(NULL, 10, NULL, &m), MOFUSION_ERROR_NULL_POINTER, "`data` is NULL");
    mofusion_model *text = NULL, *music = NULL;
    /* read in place: `bytes` stays until the model and its contexts are freed (the end) */
    OK(mofusion_model_load_from_memory(bytes, size, NULL, &text));
    OK(mofusion_model_load(argv[2], NULL, &music));
    EXPECT(mofusion_last_error() == NULL, "a successful call leaves no error");
    mofusion_model_info info, minfo;
    OK(mofusion_model_get_info(text, &info));
    OK(mofusion_model_get_info(music, &minfo));
    EXPECT(info.weights_in_place, "a malloc'd image is read in place, not copied");
    EXPECT(!minfo.weights_in_place, "a model loaded from a file owns its weights");
    EXPECT(info.conditioning == MOFUSION_CONDITIONING_TEXT && minfo.conditioning == MOFUSION_CONDITIONING_AUDIO,
           "conditioning %u %u", info.conditioning, minfo.conditioning);
    EXPECT_STATUS(mofusion_model_get_info(NULL, &info), MOFUSION_ERROR_NULL_POINTER, "`model` is NULL");
    /* the skeleton: names, parents, mirror, rest offsets */
    mofusion_joint joint;
    EXPECT_STATUS(mofusion_model_joint(text, info.joints, &joint), MOFUSION_ERROR_INVALID_ARGUMENT, "the skeleton has 21 joints");
    OK(mofusion_model_joint(text, 0, &joint));
    EXPECT(strcmp(joint.name, "Hips") == 0 && joint.parent == -1 && joint.mirror == 0 && joint.rest_offset[1] > 0.5,
           "joint 0 is %s, parent %d, rest height %g", joint.name, joint.parent, joint.rest_offset[1]);
    OK(mofusion_model_joint(text, 15, &joint));
    EXPECT(strcmp(joint.name, "Foot_L") == 0 && joint.parent == 14 && joint.mirror == 19 && !joint.contact,
           "joint 15 is %s, parent %d, mirror %u", joint.name, joint.parent, joint.mirror);
    const char *name = NULL;
    EXPECT_STATUS(mofusion_model_prompt(text, 100000, &name), MOFUSION_ERROR_INVALID_ARGUMENT, "the bank holds");
    OK(mofusion_model_prompt(text, 0, &name));

    /* contexts */
    mofusion_context *ctx = (mofusion_context *)1;
    EXPECT_STATUS(mofusion_context_new(NULL, NULL, &ctx), MOFUSION_ERROR_NULL_POINTER, "`model` is NULL");
    EXPECT(ctx == NULL, "out not cleared");
    mofusion_context_params cp = mofusion_context_default_params();
    cp.max_seconds = NAN;
    EXPECT_STATUS(mofusion_context_new(text, &cp, &ctx), MOFUSION_ERROR_INVALID_ARGUMENT, "max_seconds NaN");
    cp.max_seconds = 1000;
    EXPECT_STATUS(mofusion_context_new(text, &cp, &ctx), MOFUSION_ERROR_INVALID_ARGUMENT, "at most 600");
    cp = mofusion_context_default_params();
    cp.max_seconds = 6;
    OK(mofusion_context_new(text, &cp, &ctx));

    /* requests */
    size_t per_frame = info.joints * 3, cap = 181 * per_frame, frames = 0;
    float *a = malloc(cap * sizeof(float)), *b = malloc(cap * sizeof(float));
    /* the model's own sampler: the shipped file names none, so DDIM-20, eta 0, no guidance */
    mofusion_request advised;
    EXPECT_STATUS(mofusion_model_default_request(NULL, &advised), MOFUSION_ERROR_NULL_POINTER, "`model` is NULL");
    OK(mofusion_model_default_request(text, &advised));
    if (advised.steps != 20 || advised.eta != 0.0f || advised.guidance != 1.0f || advised.seconds != 5.0) {
        fprintf(stderr, "FAIL: the advised request is DDIM-%u eta %g guidance %g\n", advised.steps, advised.eta, advised.guidance);
        return 1;
    }
    mofusion_request r = mofusion_default_request();
    r.steps = steps;
    r.seed = 9;
    r.condition = MOFUSION_CONDITION_PROMPT;
    r.prompt = name;
    EXPECT_STATUS(mofusion_generate(NULL, &r, a, cap, NULL), MOFUSION_ERROR_NULL_POINTER, "`ctx` is NULL");
    EXPECT_STATUS(mofusion_generate(ctx, NULL, a, cap, NULL), MOFUSION_ERROR_NULL_POINTER, "`request` is NULL");
    EXPECT_STATUS(mofusion_generate(ctx, &r, NULL, cap, NULL), MOFUSION_ERROR_NULL_POINTER, "`out` is NULL");
    char need[64];
    snprintf(need, sizeof need, "needs %zu", (size_t)150 * per_frame);
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, 100, NULL), MOFUSION_ERROR_BUFFER_TOO_SMALL, need);
    r.seconds = 7;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_EXCEEDS_CONTEXT, "at most 180 frames");
    r.seconds = NAN;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "seconds NaN");
    r.seconds = 5;
    r.guidance = NAN;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "guidance");
    r.guidance = 1;
    r.eta = NAN;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "eta");
    r.eta = 0;
    r.steps = 0;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "steps");
    r.steps = steps;
    r.prompt = "a robot does the moonwalk";
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "the prompt bank holds");
    r.prompt = name;
    r.condition = 99;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "condition 99");
    r.condition = MOFUSION_CONDITION_TEXT;
    r.text = "a person jumps";
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "no text encoder");
    r.condition = MOFUSION_CONDITION_PROMPT;
    /* known frames with NaN where the mask holds them */
    float *known = calloc(150 * per_frame, sizeof(float));
    unsigned char *mask = calloc(150 * info.joints, 1);
    mask[3] = 1;
    known[3 * 3 + 1] = NAN;
    r.known_positions = known;
    r.known_mask = mask;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "set `frames`");
    r.frames = 150;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "NaN or infinity at frame 0");
    r.known_mask = NULL;
    EXPECT_STATUS(mofusion_generate(ctx, &r, a, cap, NULL), MOFUSION_ERROR_NULL_POINTER, "`known_mask` is NULL");
    r.known_positions = NULL;
    r.frames = 0;

    /* results: a warm-up, then the same bits again with no allocation */
    OK(mofusion_generate(ctx, &r, a, cap, &frames));
    EXPECT(frames == 150, "frames %zu", frames);
    COUNT("mofusion_generate (prompt)", mofusion_generate(ctx, &r, b, cap, &frames));
    EXPECT(memcmp(a, b, 150 * per_frame * sizeof(float)) == 0, "the same seed gave other bits");

    /* a stream: the same frames, chunk by chunk, no allocation in any chunk */
    mofusion_chunk c;
    EXPECT_STATUS(mofusion_stream_next(ctx, b, cap, &c), MOFUSION_ERROR_STATE, "no stream under way");
    EXPECT_STATUS(mofusion_stream_next(ctx, b, cap, NULL), MOFUSION_ERROR_NULL_POINTER, "`chunk` is NULL");
    OK(mofusion_stream_begin(ctx, &r));
    size_t got = 0, chunks = 0;
    for (;;) {
        char what[64];
        snprintf(what, sizeof what, "mofusion_stream_next (chunk %zu)", chunks);
        COUNT(what, mofusion_stream_next(ctx, b + got * per_frame, cap - got * per_frame, &c));
        if (c.frames == 0) break;
        EXPECT(c.start == got, "chunk starts at %zu, expected %zu", c.start, got);
        got += c.frames;
        chunks++;
    }
    EXPECT(got == 150 && chunks >= 2, "stream: %zu frames in %zu chunks", got, chunks);
    EXPECT(memcmp(a, b, 150 * per_frame * sizeof(float)) == 0, "the stream's frames differ from the whole motion's");
    EXPECT_STATUS(mofusion_stream_next(ctx, b, cap, &c), MOFUSION_ERROR_STATE, "no stream under way");

    /* rigid: every bone at its rest length, in the whole motion and in a stream's chunks
       (the same frames), still without allocating */
    {
        mofusion_request rr = r;
        rr.rigid = true;
        float *rest = malloc(info.joints * sizeof(float));
        int *parent = malloc(info.joints * sizeof(int));
        for (unsigned j = 0; j < info.joints; j++) {
            OK(mofusion_model_joint(text, j, &joint));
            parent[j] = joint.parent;
            rest[j] = (float)sqrt(joint.rest_offset[0] * joint.rest_offset[0] + joint.rest_offset[1] * joint.rest_offset[1] +
                                  joint.rest_offset[2] * joint.rest_offset[2]);
        }
        COUNT("mofusion_generate (rigid)", mofusion_generate(ctx, &rr, b, cap, &frames));
        double worst = 0, made = 0;
        for (size_t t = 0; t < 150; t++) {
            for (unsigned j = 0; j < info.joints; j++) {
                if (parent[j] < 0) continue;
                const float *p = b + t * per_frame + 3 * j, *q = b + t * per_frame + 3 * parent[j];
                const float *pa = a + t * per_frame + 3 * j, *qa = a + t * per_frame + 3 * parent[j];
                double l = sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
                double la = sqrt((pa[0] - qa[0]) * (pa[0] - qa[0]) + (pa[1] - qa[1]) * (pa[1] - qa[1]) +
                                 (pa[2] - qa[2]) * (pa[2] - qa[2]));
                worst = fmax(worst, fabs(l - rest[j]));
                made = fmax(made, fabs(la - rest[j]));
            }
        }
        EXPECT(worst < 1e-5 && made > 1e-3, "rigid: bones %.2g m from their rest length (%.2g without)", worst, made);
        float *s = malloc(cap * sizeof(float));
        OK(mofusion_stream_begin(ctx, &rr));
        got = 0;
        for (;;) {
            COUNT("mofusion_stream_next (rigid)", mofusion_stream_next(ctx, s + got * per_frame, cap - got * per_frame, &c));
            if (c.frames == 0) break;
            got += c.frames;
        }
        EXPECT(got == 150 && memcmp(s, b, 150 * per_frame * sizeof(float)) == 0, "a rigid stream differs from the rigid motion");
        free(s);
        free(rest);
        free(parent);
    }

    /* steering: a refused begin or change leaves the stream running, bit for bit; a change
       to another prompt goes on from the frames already made; mofusion_stream_end ends it */
    OK(mofusion_stream_begin(ctx, &r));
    mofusion_request bad = r;
    bad.steps = 0;
    EXPECT_STATUS(mofusion_stream_begin(ctx, &bad), MOFUSION_ERROR_INVALID_ARGUMENT, "steps");
    /* every sampler parameter is checked by the begin, not by the first chunk */
    bad = r;
    bad.eta = -1.0f;
    EXPECT_STATUS(mofusion_stream_begin(ctx, &bad), MOFUSION_ERROR_INVALID_ARGUMENT, "eta");
    bad = r;
    bad.guidance = NAN;
    EXPECT_STATUS(mofusion_stream_begin(ctx, &bad), MOFUSION_ERROR_INVALID_ARGUMENT, "guidance");
    EXPECT_STATUS(mofusion_stream_change(ctx, &bad), MOFUSION_ERROR_INVALID_ARGUMENT, "guidance");
    bad = r;
    bad.prompt = "a robot does the moonwalk";
    EXPECT_STATUS(mofusion_stream_change(ctx, &bad), MOFUSION_ERROR_INVALID_ARGUMENT, "the prompt bank holds");
    EXPECT_STATUS(mofusion_stream_change(NULL, &r), MOFUSION_ERROR_NULL_POINTER, "`ctx` is NULL");
    got = 0;
    for (;;) {
        OK(mofusion_stream_next(ctx, b + got * per_frame, cap - got * per_frame, &c));
        if (c.frames == 0) break;
        got += c.frames;
    }
    EXPECT(got == 150 && memcmp(a, b, 150 * per_frame * sizeof(float)) == 0, "refused changes altered the stream");
    const char *other = NULL;
    OK(mofusion_model_prompt(text, 1, &other));
    mofusion_request turn = r;
    turn.prompt = other;
    OK(mofusion_stream_begin(ctx, &r));
    OK(mofusion_stream_next(ctx, b, cap, &c));
    size_t first = c.frames;
    OK(mofusion_stream_change(ctx, &turn));
    got = first;
    for (;;) {
        OK(mofusion_stream_next(ctx, b + got * per_frame, cap - got * per_frame, &c));
        if (c.frames == 0) break;
        got += c.frames;
    }
    EXPECT(got == 150, "a changed stream gave %zu frames", got);
    EXPECT(memcmp(a, b, first * per_frame * sizeof(float)) == 0, "the frames before the change moved");
    EXPECT(memcmp(a, b, 150 * per_frame * sizeof(float)) != 0, "the change did not change the motion");
    OK(mofusion_stream_begin(ctx, &r));
    mofusion_stream_end(ctx);
    mofusion_stream_end(NULL);
    EXPECT_STATUS(mofusion_stream_next(ctx, b, cap, &c), MOFUSION_ERROR_STATE, "no stream under way");

    /* music from PCM: NaN refused, then a generation without allocating */
    mofusion_context_params mp = mofusion_context_default_params();
    mp.max_seconds = 6;
    mp.pcm_sample_rate = 22050;
    mofusion_context *mctx = NULL;
    OK(mofusion_context_new(music, &mp, &mctx));
    size_t n = 22050 * 6;
    float *pcm = malloc(n * sizeof(float));
    for (size_t i = 0; i < n; i++) pcm[i] = 0.3f * sinf(2 * 3.14159265f * 220 * i / 22050.0f) * (i % 11025 < 800);
    mofusion_request mr = mofusion_default_request();
    mr.steps = steps;
    mr.condition = MOFUSION_CONDITION_PROMPT;
    mr.prompt = name;
    EXPECT_STATUS(mofusion_generate(mctx, &mr, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "kind `audio`");
    mr.condition = MOFUSION_CONDITION_PCM;
    mr.pcm = pcm;
    mr.pcm_len = n;
    pcm[5000] = NAN;
    EXPECT_STATUS(mofusion_generate(mctx, &mr, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "NaN");
    pcm[5000] = 0;
    mr.pcm_len = 22050; /* 1 s of music for a 5 s motion */
    EXPECT_STATUS(mofusion_generate(mctx, &mr, a, cap, NULL), MOFUSION_ERROR_INVALID_ARGUMENT, "mel frames of music cover");
    mr.pcm_len = n;
    OK(mofusion_generate(mctx, &mr, a, cap, &frames));
    COUNT("mofusion_generate (PCM)", mofusion_generate(mctx, &mr, b, cap, &frames));
    EXPECT(memcmp(a, b, 150 * per_frame * sizeof(float)) == 0, "PCM: the same request gave other bits");

    /* one model shared by two threads, each with its own context: the bits of one alone */
    OK(mofusion_generate(ctx, &r, a, cap, NULL));
    struct job jobs[2];
    pthread_t threads[2];
    for (int i = 0; i < 2; i++) {
        jobs[i] = (struct job){text, r, malloc(cap * sizeof(float)), cap, MOFUSION_ERROR_RUN};
        pthread_create(&threads[i], NULL, run, &jobs[i]);
    }
    for (int i = 0; i < 2; i++) {
        pthread_join(threads[i], NULL);
        EXPECT(jobs[i].status == MOFUSION_OK, "thread %d: %s", i, mofusion_status_string(jobs[i].status));
        EXPECT(memcmp(jobs[i].out, a, 150 * per_frame * sizeof(float)) == 0, "thread %d: other bits", i);
        free(jobs[i].out);
    }

    /* a model freed before its context: the context keeps it alive (the prompt's name is the
       handle's, so it is copied first) */
    char *copy = strdup(name);
    r.prompt = copy;
    mofusion_model_free(text);
    OK(mofusion_generate(ctx, &r, b, cap, NULL));
    EXPECT(memcmp(a, b, 150 * per_frame * sizeof(float)) == 0, "after mofusion_model_free: other bits");

    mofusion_context_free(mctx);
    mofusion_context_free(ctx);
    mofusion_model_free(music);
    mofusion_model_free(NULL);
    mofusion_context_free(NULL);
    mofusion_text_encoder_free(NULL);
    free(bytes); free(copy); free(pcm); free(known); free(mask); free(a); free(b);
    if (failures) {
        fprintf(stderr, "%d failures\n", failures);
        return 1;
    }
    printf("capi_test: all checks passed\n");
    return 0;
}
