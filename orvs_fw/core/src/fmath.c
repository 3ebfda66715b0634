/* fmath.c: see fmath.h. Every operation is a single IEEE binary32 operation in a
 * fixed order (the build has no FMA contraction: -std=c11 on GCC, and x86-64's
 * baseline has no FMA), so the results are the same bits on every target. */
#include "fmath.h"

#include <math.h>
#include <stdint.h>

#define PIO2_1 1.5703125f            /* pi/2 in three parts (Cody-Waite) */
#define PIO2_2 4.837512969970703e-4f
#define PIO2_3 7.549789948768648e-8f
#define TWO_OVER_PI 0.636619772367581f

static float sin_poly(float r)
{
    float z = r * r;
    return r + r * z * ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f);
}

static float cos_poly(float r)
{
    float z = r * r;
    return 1.0f - 0.5f * z +
           z * z * ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z + 4.166664568298827e-2f);
}

/* floorf for the range reductions, without the libm call (the M4's FPv4 has no
 * rounding instruction): below 2^23 a truncating conversion and one compare
 * give floorf's value exactly (callers never pass -0: their arguments are
 * t + 0.5 or k / 4 of such a k); larger, NaN or infinite values go to floorf. */
static inline float fm_floor(float v)
{
    if (!(fabsf(v) < 8388608.0f))
        return floorf(v);
    const float t = (float)(int32_t)v;
    return t > v ? t - 1.0f : t;
}

void fm_sincosf(float x, float *s, float *c)
{
    if (!isfinite(x)) {
        *s = *c = x - x;  /* NaN */
        return;
    }
    float k = fm_floor(x * TWO_OVER_PI + 0.5f);
    float r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    float sr = sin_poly(r), cr = cos_poly(r);
    int q = (int)(k - 4.0f * fm_floor(k * 0.25f));  /* k mod 4, exact for |k| < 2^24 */
    switch (q) {
    case 0: *s = sr; *c = cr; break;
    case 1: *s = cr; *c = -sr; break;
    case 2: *s = -sr; *c = -cr; break;
    default: *s = -cr; *c = sr; break;
    }
}

float fm_sinf(float x)
{
    float s, c;
    fm_sincosf(x, &s, &c);
    return s;
}

float fm_cosf(float x)
{
    float s, c;
    fm_sincosf(x, &s, &c);
    return c;
}

float fm_tanf(float x)
{
    float s, c;
    fm_sincosf(x, &s, &c);
    return s / c;
}

float fm_atanf(float x)
{
    if (isnan(x))
        return x;
    float sign = x < 0.0f ? -1.0f : 1.0f;
    float a = fabsf(x), base = 0.0f;
    if (a > 2.414213562373095f) {        /* tan(3 pi / 8) */
        base = 1.5707963267948966f;
        a = -1.0f / a;
    } else if (a > 0.4142135623730950f) { /* tan(pi / 8) */
        base = 0.7853981633974483f;
        a = (a - 1.0f) / (a + 1.0f);
    }
    float z = a * a;
    float p = (((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z -
               3.33329491539e-1f) * z * a + a;
    return sign * (base + p);
}

float fm_atan2f(float y, float x)
{
    if (isnan(x) || isnan(y))
        return x + y;
    if (x == 0.0f) {
        if (y > 0.0f)
            return 1.5707963267948966f;
        if (y < 0.0f)
            return -1.5707963267948966f;
        return 0.0f;
    }
    float a = fm_atanf(y / x);
    if (x > 0.0f)
        return a;
    return y >= 0.0f ? a + 3.141592653589793f : a - 3.141592653589793f;
}

float fm_expf(float x)
{
    if (isnan(x))
        return x;
    if (x > 88.0f)
        return INFINITY;
    if (x < -87.0f)
        return 0.0f;
    /* e^x = 2^k e^r, r = x - k ln 2 in [-ln2/2, ln2/2] (Cody-Waite), Taylor to r^7 */
    float k = fm_floor(x * 1.4426950408889634f + 0.5f);
    float r = (x - k * 0.693359375f) + k * 2.12194440e-4f;
    float p = 1.0f + r * (1.0f + r * (0.5f + r * (1.6666666e-1f + r * (4.1666668e-2f +
              r * (8.3333338e-3f + r * (1.3888889e-3f + r * 1.9841270e-4f))))));
    return ldexpf(p, (int)k);
}
