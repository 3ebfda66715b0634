/* check.h: the unit tests' minimal assert harness (no framework download).
 * CHECK* record a failure with file:line and keep going; each test program
 * returns nonzero if anything failed, which is all ctest needs. */
#ifndef ORVS_TEST_CHECK_H
#define ORVS_TEST_CHECK_H

#include <math.h>
#include <stdio.h>

static int check_failures;
static int check_count;

#define CHECK(cond)                                                                   \
    do {                                                                              \
        check_count++;                                                                \
        if (!(cond)) {                                                                \
            check_failures++;                                                         \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); \
        }                                                                             \
    } while (0)

#define CHECK_EQ_INT(a, b)                                                             \
    do {                                                                               \
        long long va_ = (long long)(a), vb_ = (long long)(b);                          \
        check_count++;                                                                 \
        if (va_ != vb_) {                                                              \
            check_failures++;                                                          \
            fprintf(stderr, "%s:%d: %s == %s failed: %lld != %lld\n", __FILE__, __LINE__, \
                    #a, #b, va_, vb_);                                                 \
        }                                                                              \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                          \
    do {                                                                               \
        double va_ = (double)(a), vb_ = (double)(b), vt_ = (double)(tol);              \
        check_count++;                                                                 \
        if (!(fabs(va_ - vb_) <= vt_)) {                                               \
            check_failures++;                                                          \
            fprintf(stderr, "%s:%d: |%s - %s| <= %s failed: %.9g vs %.9g (tol %.3g)\n", \
                    __FILE__, __LINE__, #a, #b, #tol, va_, vb_, vt_);                  \
        }                                                                              \
    } while (0)

#define RUN(test)                                  \
    do {                                           \
        int before_ = check_failures;              \
        test();                                    \
        fprintf(stderr, "%s %s\n", check_failures == before_ ? "ok  " : "FAIL", #test); \
    } while (0)

#define CHECK_DONE()                                                              \
    (fprintf(stderr, "%d checks, %d failed\n", check_count, check_failures),      \
     check_failures ? 1 : 0)

#endif
