/* The C library end to end: load the shipped models, generate 5 s from a prompt and 5 s from
 * a WAV buffer, stream 5 chunks (timing the first frame and each chunk), write a CSV.
 *
 *     cargo build --release -p mofusion-runtime
 *     cc -O2 -Iruntime/include runtime/examples/c/example.c target/release/libmofusion.a \
 *        -lpthread -ldl -lm -o target/example
 *     target/example models/bandai-text-int8.safetensors models/bandai-audio-int8.safetensors motion.csv
 */
#include "mofusion.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define CHECK(call)                                                                        \
    do {                                                                                   \
        mofusion_status s_ = (call);                                                       \
        if (s_ != MOFUSION_OK) {                                                           \
            fprintf(stderr, "%s:%d: %s: %s\n", __FILE__, __LINE__, mofusion_status_string(s_), \
                    mofusion_last_error());                                                \
            exit(1);                                                                       \
        }                                                                                  \
    } while (0)

static double now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

/* A mono 16-bit PCM WAV file in memory: a 120 BPM click over a low tone. */
static unsigned char *make_wav(unsigned rate, double seconds, size_t *len) {
    size_t n = (size_t)(rate * seconds);
    size_t bytes = 44 + 2 * n;
    unsigned char *w = calloc(bytes, 1);
    unsigned data = (unsigned)(2 * n), riff = (unsigned)(bytes - 8), fmt = 16, byte_rate = rate * 2;
    unsigned short pcm = 1, channels = 1, align = 2, bits = 16;
    memcpy(w, "RIFF", 4); memcpy(w + 4, &riff, 4); memcpy(w + 8, "WAVEfmt ", 8);
    memcpy(w + 16, &fmt, 4); memcpy(w + 20, &pcm, 2); memcpy(w + 22, &channels, 2);
    memcpy(w + 24, &rate, 4); memcpy(w + 28, &byte_rate, 4); memcpy(w + 32, &align, 2);
    memcpy(w + 34, &bits, 2); memcpy(w + 36, "data", 4); memcpy(w + 40, &data, 4);
    for (size_t i = 0; i < n; i++) {
        double t = (double)i / rate, beat = fmod(t, 0.5);
        double v = 0.2 * sin(2 * M_PI * 110 * t) + (beat < 0.01 ? 0.7 * sin(2 * M_PI * 2000 * t) : 0.0);
        short s = (short)(v * 32767);
        memcpy(w + 44 + 2 * i, &s, 2);
    }
    *len = bytes;
    return w;
}

/* The samples of a mono 16-bit PCM WAV buffer as floats in [-1, 1]; NULL if it is not one. */
static float *wav_samples(const unsigned char *w, size_t len, unsigned *rate, size_t *n) {
    unsigned short pcm, channels, bits;
    unsigned data;
    if (len < 44 || memcmp(w, "RIFF", 4) || memcmp(w + 8, "WAVEfmt ", 8)) return NULL;
    memcpy(&pcm, w + 20, 2); memcpy(&channels, w + 22, 2); memcpy(rate, w + 24, 4);
    memcpy(&bits, w + 34, 2); memcpy(&data, w + 40, 4);
    if (pcm != 1 || channels != 1 || bits != 16 || 44 + (size_t)data > len) return NULL;
    *n = data / 2;
    float *x = malloc(*n * sizeof(float));
    for (size_t i = 0; i < *n; i++) {
        short s;
        memcpy(&s, w + 44 + 2 * i, 2);
        x[i] = s / 32768.0f;
    }
    return x;
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s TEXT_MODEL AUDIO_MODEL OUT.csv\n", argv[0]);
        return 2;
    }
    printf("mofusion %s\n", mofusion_version());

    /* 5 s from the text model's first prompt */
    mofusion_model *text = NULL;
    CHECK(mofusion_model_load(argv[1], NULL, &text));
    mofusion_model_info info;
    CHECK(mofusion_model_get_info(text, &info));
    const char *prompt = NULL;
    CHECK(mofusion_model_prompt(text, 0, &prompt));
    mofusion_context *ctx = NULL;
    CHECK(mofusion_context_new(text, NULL, &ctx));
    mofusion_request req = mofusion_default_request();
    req.seed = 1;
    req.steps = 10;
    req.condition = MOFUSION_CONDITION_PROMPT;
    req.prompt = prompt;
    size_t cap = (size_t)(10 * info.fps + 1) * info.joints * 3, frames = 0;
    float *motion = malloc(cap * sizeof(float));
    double t0 = now_ms();
    CHECK(mofusion_generate(ctx, &req, motion, cap, &frames));
    printf("prompt \"%s\": %zu frames of %u joints in %.1f ms (context %zu bytes)\n", prompt, frames,
           info.joints, now_ms() - t0, mofusion_context_memory_bytes(ctx));
    FILE *csv = fopen(argv[3], "w");
    if (!csv) { perror(argv[3]); return 1; }
    fprintf(csv, "frame,joint,x,y,z\n");
    for (size_t f = 0; f < frames; f++)
        for (unsigned j = 0; j < info.joints; j++) {
            const float *p = motion + (f * info.joints + j) * 3;
            fprintf(csv, "%zu,%u,%.6f,%.6f,%.6f\n", f, j, p[0], p[1], p[2]);
        }
    fclose(csv);

    /* 5 s from a WAV buffer with the music model */
    mofusion_model *music = NULL;
    CHECK(mofusion_model_load(argv[2], NULL, &music));
    mofusion_model_info minfo;
    CHECK(mofusion_model_get_info(music, &minfo));
    size_t wav_len = 0, n = 0;
    unsigned rate = 0;
    unsigned char *wav = make_wav(44100, 6.0, &wav_len);
    float *pcm = wav_samples(wav, wav_len, &rate, &n);
    if (!pcm) { fprintf(stderr, "not a 16-bit mono WAV\n"); return 1; }
    mofusion_context_params mp = mofusion_context_default_params();
    mp.pcm_sample_rate = rate;
    mofusion_context *mctx = NULL;
    CHECK(mofusion_context_new(music, &mp, &mctx));
    mofusion_request mreq = mofusion_default_request();
    mreq.steps = 10;
    mreq.condition = MOFUSION_CONDITION_PCM;
    mreq.pcm = pcm;
    mreq.pcm_len = n;
    size_t mcap = (size_t)(10 * minfo.fps + 1) * minfo.joints * 3, mframes = 0;
    float *dance = malloc(mcap * sizeof(float));
    t0 = now_ms();
    CHECK(mofusion_generate(mctx, &mreq, dance, mcap, &mframes));
    printf("WAV buffer (%u Hz, %zu samples): %zu frames of %u joints in %.1f ms\n", rate, n, mframes,
           minfo.joints, now_ms() - t0);

    /* a stream of 5 chunks: the model's 120-frame windows overlapping by 90, 1 s per chunk at
       30 fps (shorter windows make the motion faster, and seams show: tests/tests/generate.rs) */
    mofusion_context_params sp = mofusion_context_default_params();
    sp.overlap_frames = 90;
    mofusion_context *sctx = NULL;
    CHECK(mofusion_context_new(text, &sp, &sctx));
    size_t chunk_cap = mofusion_context_max_chunk_frames(sctx) * info.joints * 3;
    float *chunk = malloc(chunk_cap * sizeof(float));
    mofusion_request sreq = req;
    sreq.frames = 240; /* five windows: chunks of 75, 30, 30, 30 and the last window's 75 frames */
    t0 = now_ms();
    CHECK(mofusion_stream_begin(sctx, &sreq));
    for (int i = 0;; i++) {
        mofusion_chunk c;
        double t = now_ms();
        CHECK(mofusion_stream_next(sctx, chunk, chunk_cap, &c));
        if (c.frames == 0) break;
        printf("chunk %d: frames %zu..%zu in %.1f ms%s\n", i, c.start, c.start + c.frames, now_ms() - t,
               i == 0 ? " (time to first frame)" : "");
    }
    printf("stream of %zu frames in %.1f ms\n", (size_t)sreq.frames, now_ms() - t0);

    free(chunk); free(dance); free(pcm); free(wav); free(motion);
    mofusion_context_free(sctx);
    mofusion_context_free(mctx);
    mofusion_context_free(ctx);
    mofusion_model_free(music);
    mofusion_model_free(text);
    return 0;
}
