// The header compiles as C++ and its functions link from C++ (built and run by .ci/run).
#include "mofusion.h"

#include <cstdio>
#include <cstring>

int main() {
    mofusion_request r = mofusion_default_request();
    mofusion_model *model = nullptr;
    mofusion_status s = mofusion_model_load(nullptr, nullptr, &model);
    std::printf("mofusion %s from C++: %s (%s); default request %.1f s\n", mofusion_version(),
                mofusion_status_string(s), mofusion_last_error(), static_cast<double>(r.seconds));
    return s == MOFUSION_ERROR_NULL_POINTER && model == nullptr &&
                   std::strstr(mofusion_last_error(), "`path` is NULL") != nullptr
               ? 0
               : 1;
}
