/* One motion through the C API, its floats written raw: what the Python tests compare the
 * package's bits with.
 *
 *     c_generate MODEL PROMPT SECONDS STEPS SEED OUT.f32
 */
#include "mofusion.h"

#include <stdio.h>
#include <stdlib.h>

#define CHECK(call)                                                                       \
    do {                                                                                  \
        mofusion_status s_ = (call);                                                      \
        if (s_ != MOFUSION_OK) {                                                          \
            fprintf(stderr, "%s: %s\n", mofusion_status_string(s_), mofusion_last_error()); \
            return 1;                                                                     \
        }                                                                                 \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 7) {
        fprintf(stderr, "usage: %s MODEL PROMPT SECONDS STEPS SEED OUT.f32\n", argv[0]);
        return 2;
    }
    mofusion_model *model = NULL;
    CHECK(mofusion_model_load(argv[1], NULL, &model));
    mofusion_model_info info;
    CHECK(mofusion_model_get_info(model, &info));
    mofusion_context_params params = mofusion_context_default_params();
    params.threads = 1;
    mofusion_context *ctx = NULL;
    CHECK(mofusion_context_new(model, &params, &ctx));
    mofusion_request req = mofusion_default_request();
    req.seconds = (float)atof(argv[3]);
    req.steps = (unsigned)atoi(argv[4]);
    req.seed = strtoull(argv[5], NULL, 10);
    req.condition = MOFUSION_CONDITION_PROMPT;
    req.prompt = argv[2];
    size_t cap = (size_t)(req.seconds * info.fps + 1) * info.joints * 3, frames = 0;
    float *motion = malloc(cap * sizeof(float));
    CHECK(mofusion_generate(ctx, &req, motion, cap, &frames));
    FILE *out = fopen(argv[6], "wb");
    if (!out || fwrite(motion, sizeof(float), frames * info.joints * 3, out) != frames * info.joints * 3) {
        perror(argv[6]);
        return 1;
    }
    fclose(out);
    mofusion_context_free(ctx);
    mofusion_model_free(model);
    free(motion);
    return 0;
}
