/* Counting the allocations inside a call, for the examples that prove "no allocation": link
 * with -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=posix_memalign,--wrap=aligned_alloc
 * and set `counting` around the call; `allocations` is what it asked for. Built with -DNO_COUNT
 * (AddressSanitizer replaces malloc itself) the wrappers are left out and nothing is counted. */
#ifndef MOFUSION_COUNT_ALLOCATIONS_H
#define MOFUSION_COUNT_ALLOCATIONS_H
#include <stddef.h>

static volatile int counting = 0;
static long allocations = 0;

#ifndef NO_COUNT
static void note(void) {
    if (counting) __atomic_fetch_add(&allocations, 1, __ATOMIC_SEQ_CST);
}
void *__real_malloc(size_t);
void *__real_calloc(size_t, size_t);
void *__real_realloc(void *, size_t);
int __real_posix_memalign(void **, size_t, size_t);
void *__real_aligned_alloc(size_t, size_t);
void *__wrap_malloc(size_t n) { note(); return __real_malloc(n); }
void *__wrap_calloc(size_t a, size_t b) { note(); return __real_calloc(a, b); }
void *__wrap_realloc(void *p, size_t n) { note(); return __real_realloc(p, n); }
int __wrap_posix_memalign(void **p, size_t a, size_t n) { note(); return __real_posix_memalign(p, a, n); }
void *__wrap_aligned_alloc(size_t a, size_t n) { note(); return __real_aligned_alloc(a, n); }
#endif
#endif
