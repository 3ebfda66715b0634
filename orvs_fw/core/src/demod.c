/* demod.c: amplitude estimators over one channel pair, each sample at its true
 * time (interleaved channels are not simultaneous).
 *
 * rectified: the thesis's; per channel, mean removal and the mean absolute
 *   deviation over the window (the listing sums; the count rescales both alike).
 *
 * lockin: a matched filter for the band-passed square wave. Each channel is fit
 *   by least squares with offset + odd harmonics 1, 3, 5 (cos, sin) over the
 *   longest whole number of periods at the tracked frequency. Why harmonics:
 *   after the front end's 1 kHz poles they still carry ~5 % of the signal power,
 *   which a fundamental-only fit throws away, and, left out of the model, they
 *   leak into the fundamental differently for the two interleaved channels
 *   (ratio errors of ~1e-3 at a 3 % frequency offset). Why not more: the 7th and
 *   9th gain little (harmonics above the per-channel Nyquist alias anyway and
 *   leave ~5e-4 in Xm, 0.008 deg), and the fit cost grows as the square. A
 *   harmonic is used only below 0.4 x the per-channel sample rate and while each
 *   channel keeps twice as many samples as parameters. Why the
 *   template from the pair's sum: both channels of a pair see the same beacon
 *   through identical filters, so they have the same waveform and phase and
 *   differ only in amplitude; the sum's coefficient vector T (the higher-SNR
 *   channel combination) is that common shape, and projecting each channel's
 *   coefficients on it gives an estimate that does not depend on the beacon's
 *   phase and is not rectified by noise (no per-channel magnitude). A harmonic
 *   enters the template weighted by its own SNR (shrinkage), so at low
 *   SNR the filter falls back to the fundamental instead of projecting on noise.
 *   Amplitudes are in fundamental units [counts, peak]: at high SNR
 *   A_a + A_b = |T_1|, the sum's fundamental amplitude.
 *   Noise: the difference d = c_a - c_b has its signal along T too, so its
 *   component orthogonal to T (2H - 1 dimensions) is pure noise, whatever the
 *   waveform, the phase or a frequency error (all common to both channels).
 *   That gives a per-window noise variance without knowing the signal model
 *   perfectly; measure.c smooths it across frames. Assumes the two channels'
 *   noises are independent with equal variance (detector and op-amp noise of two
 *   identical chains).
 *
 * track_freq: the frequency maximising the explained energy of the same
 *   harmonic least-squares model over all samples of the pair, on a grid across
 *   +/- tol, refined by parabolic interpolation (and, with more than 3 grid
 *   points, once more on a 4x finer grid). measure.c uses it to acquire the
 *   beacon, then follows it by the phase advance between frames.
 *
 * Cost: one cosf/sinf per channel start, then a complex rotation per sample by
 *   the time step (recomputed only when the step changes), renormalised, the
 *   harmonics as powers of it; for uniformly spaced samples (the plans' case)
 *   the normal matrix in closed form (geometric series), so a sample costs the
 *   rotation and 7 multiply-adds. Exact for any sample times. */
#include "orvs/demod.h"

#include <math.h>
#include <string.h>

#define TWO_PI 6.28318531f
#define NH_MAX 3
#define NP_MAX (1 + 2 * NH_MAX)
#define TRACK_POINTS 5u
#define TRACK_HARMONICS 3
/* Harmonic shrinkage 1 - K v / |T_h|^2. K = 2 would be the Wiener weight; 6 keeps
 * a noise-only harmonic out 95 % of the time (|T_h|^2 / v is chi-square with 2
 * dof), so pure noise does not look like signal, at the cost of admitting the
 * harmonics only at fundamental SNR > ~12 (3rd) where they add ~0.2 dB. */
#define WIENER_K 6.0f

static const uint8_t harm[NH_MAX] = {1u, 3u, 5u};  /* odd: a square wave's */

typedef struct {
    uint8_t ch;
    uint16_t n;          /* samples of the channel in the frame */
    uint16_t skip, m;    /* fit window: occurrences skip .. skip + m - 1 */
    uint16_t min, max;
    uint32_t t_first, t_last;
    uint32_t sum;
    uint32_t step_ns;    /* time step between its samples, if uniform */
    uint8_t uniform;     /* every step equal (and > 0): closed-form normal matrix */
    float mean;          /* over all its samples [counts] */
} chan_t;

typedef struct {
    chan_t c[2];
    int64_t t_ref;       /* phase reference [ns from frame t0] */
    uint8_t saturated;
} pair_t;

static uint16_t n_valid(const orvs_frame_t *f)
{
    return f->n > ORVS_MAX_SAMPLES ? (uint16_t)ORVS_MAX_SAMPLES : f->n;
}

static void pair_scan(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, uint16_t sat_low,
                      uint16_t sat_high, pair_t *p)
{
    memset(p, 0, sizeof *p);
    p->c[0].ch = ch_a;
    p->c[1].ch = ch_b;
    for (int c = 0; c < 2; c++)
        p->c[c].min = 0xFFFFu;
    uint16_t nv = n_valid(f);
    for (uint16_t k = 0; k < nv; k++) {
        const orvs_sample_t *s = &f->s[k];
        int c = s->channel == ch_a ? 0 : (s->channel == ch_b ? 1 : -1);
        if (c < 0)
            continue;
        chan_t *q = &p->c[c];
        if (q->n == 0u) {
            q->t_first = s->t_ns;
            q->uniform = 1u;
        } else {
            uint32_t dt = s->t_ns - q->t_last;  /* unsigned: a step back is huge, not uniform */
            if (q->n == 1u)
                q->step_ns = dt;
            else if (dt != q->step_ns)
                q->uniform = 0u;
        }
        q->t_last = s->t_ns;
        q->n++;
        q->sum += s->value;
        if (s->value < q->min)
            q->min = s->value;
        if (s->value > q->max)
            q->max = s->value;
    }
    int64_t lo = INT64_MAX, hi = INT64_MIN;
    for (int c = 0; c < 2; c++) {
        chan_t *q = &p->c[c];
        if (q->n < 2u || q->step_ns == 0u || q->step_ns > 0x7FFFFFFFu)
            q->uniform = 0u;
        q->skip = 0u;
        q->m = q->n;
        if (q->n == 0u) {
            q->min = 0u;
            continue;
        }
        q->mean = (float)q->sum / (float)q->n;
        if (q->min < sat_low || q->max > sat_high)
            p->saturated = 1u;
        if ((int64_t)q->t_first < lo)
            lo = (int64_t)q->t_first;
        if ((int64_t)q->t_last > hi)
            hi = (int64_t)q->t_last;
    }
    p->t_ref = (lo <= hi) ? lo + (hi - lo) / 2 : 0;
}

/* Mean spacing of a channel's samples [s], 0 when not defined. */
static float spacing_s(const chan_t *q)
{
    if (q->n < 2u)
        return 0.0f;
    int64_t dt = (int64_t)q->t_last - (int64_t)q->t_first;
    if (dt <= 0)
        return 0.0f;
    return (float)dt * 1e-9f / (float)(q->n - 1u);
}

/* Longest whole number of periods both channels cover, centred in each. */
static void select_window(pair_t *p, float freq)
{
    float d[2] = {spacing_s(&p->c[0]), spacing_s(&p->c[1])};
    if (!(d[0] > 0.0f && d[1] > 0.0f))
        return;
    float cov0 = (float)p->c[0].n * d[0], cov1 = (float)p->c[1].n * d[1];
    float cov = cov0 < cov1 ? cov0 : cov1;
    float periods = floorf(cov * freq + 1e-3f);
    if (!(periods >= 1.0f) || !isfinite(periods))
        return;
    for (int c = 0; c < 2; c++) {
        chan_t *q = &p->c[c];
        float mf = periods / (freq * d[c]) + 0.5f;
        if (!(mf <= (float)q->n))
            mf = (float)q->n;
        if (mf < 1.0f)
            mf = 1.0f;
        q->m = (uint16_t)mf;
        q->skip = (uint16_t)((q->n - q->m) / 2u);
    }
}

/* Harmonics usable at this sampling: below 0.4 x the per-channel rate, and few
 * enough that each channel keeps twice as many samples as parameters. */
static int n_harmonics(const pair_t *p, float freq)
{
    float d = spacing_s(&p->c[0]);
    float d1 = spacing_s(&p->c[1]);
    if (d1 > d)
        d = d1;
    uint16_t m = p->c[0].m < p->c[1].m ? p->c[0].m : p->c[1].m;
    int nh = 1;
    while (nh < NH_MAX && d > 0.0f && (float)harm[nh] * freq * d < 0.4f &&
           (int)m >= 2 * (1 + 2 * (nh + 1)))
        nh++;
    return nh;
}

/* Solve the normal equations M x = r (M symmetric, upper triangle filled) by
 * Cholesky with a tiny ridge. Singular or non-finite: x = 0. */
static void solve(int np, float M[NP_MAX][NP_MAX], const float r[NP_MAX], float x[NP_MAX])
{
    float L[NP_MAX][NP_MAX];
    float y[NP_MAX];
    for (int i = 0; i < np; i++) {
        for (int j = 0; j <= i; j++) {
            float s = M[j][i];
            if (i == j)
                s += 1e-6f * s + 1e-12f;
            for (int k = 0; k < j; k++)
                s -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(s > 0.0f) || !isfinite(s)) {
                    for (int q = 0; q < np; q++)
                        x[q] = 0.0f;
                    return;
                }
                L[i][i] = sqrtf(s);
            } else {
                L[i][j] = s / L[j][j];
            }
        }
    }
    for (int i = 0; i < np; i++) {
        float s = r[i];
        for (int k = 0; k < i; k++)
            s -= L[i][k] * y[k];
        y[i] = s / L[i][i];
    }
    for (int i = np - 1; i >= 0; i--) {
        float s = y[i];
        for (int k = i + 1; k < np; k++)
            s -= L[k][i] * x[k];
        x[i] = s / L[i][i];
    }
    for (int i = 0; i < np; i++)
        if (!isfinite(x[i]))
            x[i] = 0.0f;
}

typedef struct {
    float zr, zi;       /* e^{i omega (t - t_ref)} */
    float wr, wi;       /* rotation by the last step */
    int64_t step_ns;
    uint32_t t_prev;
    uint8_t started;
} osc_t;

static void osc_advance(osc_t *o, float omega, int64_t t_ref, uint32_t t)
{
    if (!o->started) {
        float th = omega * ((float)((int64_t)t - t_ref) * 1e-9f);
        o->zr = cosf(th);
        o->zi = sinf(th);
        o->started = 1u;
        o->step_ns = INT64_MIN;
    } else {
        int64_t dt = (int64_t)t - (int64_t)o->t_prev;
        if (dt != o->step_ns) {
            float ph = omega * ((float)dt * 1e-9f);
            o->wr = cosf(ph);
            o->wi = sinf(ph);
            o->step_ns = dt;
        }
        float r = o->zr * o->wr - o->zi * o->wi;
        float i = o->zr * o->wi + o->zi * o->wr;
        float g = 1.5f - 0.5f * (r * r + i * i);  /* keep |z| = 1 */
        o->zr = r * g;
        o->zi = i * g;
    }
    o->t_prev = t;
}

/* Normal matrix of a uniformly sampled window in closed form. With th_k = th0 +
 * k phi, every product of two basis functions is a sum of cos/sin of m th
 * (m = 0..10, odd harmonics 1, 3, 5), and sum_k e^{i m th_k} is a geometric
 * series: G_m = e^{i m th0} (1 - e^{i m phi n}) / (1 - e^{i m phi}). That
 * replaces the 28 products per sample by ~30 complex operations per channel.
 * Returns 0 (accumulate directly instead) where a ratio is ill-conditioned
 * (m phi near a multiple of 2 pi: a harmonic at the sampling rate). */
#define GMAX 11

static void cexp_powers(float x, float re[GMAX], float im[GMAX])
{
    re[0] = 1.0f;
    im[0] = 0.0f;
    re[1] = cosf(x);
    im[1] = sinf(x);
    for (int m = 2; m < GMAX; m++) {
        re[m] = re[m - 1] * re[1] - im[m - 1] * im[1];
        im[m] = re[m - 1] * im[1] + im[m - 1] * re[1];
    }
}

static int gram_closed(float th0, float phi, uint16_t n, float M[NP_MAX][NP_MAX])
{
    float ar[GMAX], ai[GMAX], wr[GMAX], wi[GMAX], Wr[GMAX], Wi[GMAX];
    float gr[GMAX], gi[GMAX];
    cexp_powers(th0, ar, ai);
    cexp_powers(phi, wr, wi);
    cexp_powers(phi * (float)n, Wr, Wi);
    gr[0] = (float)n;
    gi[0] = 0.0f;
    for (int m = 1; m < GMAX; m++) {
        float dr = 1.0f - wr[m], di = -wi[m];     /* 1 - w^m */
        float d2 = dr * dr + di * di;
        if (!(d2 > 1e-4f))
            return 0;
        float nr = 1.0f - Wr[m], ni = -Wi[m];     /* 1 - w^(m n) */
        float qr = (nr * dr + ni * di) / d2, qi = (ni * dr - nr * di) / d2;
        gr[m] = ar[m] * qr - ai[m] * qi;
        gi[m] = ar[m] * qi + ai[m] * qr;
    }
    /* basis index -> harmonic (0 = constant) and kind (0 cos, 1 sin) */
    static const uint8_t hh[NP_MAX] = {0u, 1u, 1u, 3u, 3u, 5u, 5u};
    static const uint8_t sn[NP_MAX] = {0u, 0u, 1u, 0u, 1u, 0u, 1u};
    for (int i = 0; i < NP_MAX; i++)
        for (int j = i; j < NP_MAX; j++) {
            int a = hh[i], b = hh[j];
            int sum = a + b, dif = a - b;  /* dif <= 0 (basis ordered by harmonic) */
            float cs = gr[sum], ss = gi[sum];
            float cd = gr[-dif], sd = -gi[-dif];  /* G_{-m} = conj(G_m) */
            float v;
            if (!sn[i] && !sn[j])
                v = 0.5f * (cd + cs);               /* cos a cos b */
            else if (sn[i] && sn[j])
                v = 0.5f * (cd - cs);               /* sin a sin b */
            else if (!sn[i])
                v = 0.5f * (ss - sd);               /* cos a sin b */
            else
                v = 0.5f * (ss + sd);               /* sin a cos b */
            if (i == 0)  /* the constant is cos 0: the product is the other's sum */
                v = sn[j] ? gi[b] : gr[b];
            M[i][j] = v;
        }
    M[0][0] = (float)n;
    return 1;
}

/* Normal equations of one channel's window for the full basis {1, cos h th,
 * sin h th : h = 1, 3, 5}. The loops have constant bounds so the compiler
 * unrolls them; a fit with fewer harmonics solves the leading sub-block (the
 * basis is ordered by harmonic). One channel per pass keeps the accumulators
 * local. */
static void accumulate_chan(const orvs_frame_t *f, const pair_t *p, int c, float omega,
                            float M[NP_MAX][NP_MAX], float r[NP_MAX], int64_t *tsum,
                            uint16_t *used)
{
    const chan_t *q = &p->c[c];
    osc_t o;
    memset(&o, 0, sizeof o);
    float acc[NP_MAX][NP_MAX];
    float rr[NP_MAX];
    memset(acc, 0, sizeof acc);
    memset(rr, 0, sizeof rr);
    int64_t ts = 0;
    uint16_t n = 0, occ = 0;
    const uint16_t lo = q->skip, hi_occ = (uint16_t)(q->skip + q->m);
    int closed = 0;
    if (q->uniform && q->m >= 2u) {
        int64_t t0 = (int64_t)q->t_first + (int64_t)q->step_ns * q->skip - p->t_ref;
        closed = gram_closed(omega * ((float)t0 * 1e-9f), omega * ((float)q->step_ns * 1e-9f),
                             q->m, acc);
    }
    const uint16_t nv = n_valid(f);
    for (uint16_t k = 0; k < nv; k++) {
        const orvs_sample_t *s = &f->s[k];
        if (s->channel != q->ch)
            continue;
        uint16_t this_occ = occ++;
        if (this_occ < lo || this_occ >= hi_occ)
            continue;
        osc_advance(&o, omega, p->t_ref, s->t_ns);
        const float zr = o.zr, zi = o.zi;
        const float z2r = zr * zr - zi * zi, z2i = 2.0f * zr * zi;
        const float c3 = zr * z2r - zi * z2i, s3 = zr * z2i + zi * z2r;  /* z^3 */
        const float c5 = c3 * z2r - s3 * z2i, s5 = c3 * z2i + s3 * z2r;  /* z^5 */
        const float b[NP_MAX] = {1.0f, zr, zi, c3, s3, c5, s5};
        const float y = (float)s->value - q->mean;
#pragma GCC unroll 7
        for (int i = 0; i < NP_MAX; i++)
            rr[i] += b[i] * y;
        if (!closed) {
#pragma GCC unroll 7
            for (int i = 0; i < NP_MAX; i++)
#pragma GCC unroll 7
                for (int j = i; j < NP_MAX; j++)
                    acc[i][j] += b[i] * b[j];
        }
        ts += (int64_t)s->t_ns - p->t_ref;
        n++;
    }
    memcpy(M, acc, sizeof acc);
    memcpy(r, rr, sizeof rr);
    *tsum += ts;
    *used = n;
}

/* Least-squares fit of both channels of p (their windows) with offset and nh
 * harmonics at freq. coef[c] = {offset, cos h1, sin h1, cos h2, ...}. Returns the
 * explained sum of squares of both channels. */
static float fit_pair(const orvs_frame_t *f, const pair_t *p, float freq, int nh,
                      float coef[2][NP_MAX], int64_t *tsum, uint16_t used[2])
{
    const int np = 1 + 2 * nh;
    const float omega = TWO_PI * freq;
    float M[NP_MAX][NP_MAX];
    float r[NP_MAX];
    float ess = 0.0f;
    *tsum = 0;
    for (int c = 0; c < 2; c++) {
        accumulate_chan(f, p, c, omega, M, r, tsum, &used[c]);
        solve(np, M, r, coef[c]);
        for (int i = 0; i < np; i++)
            ess += coef[c][i] * r[i];
    }
    return isfinite(ess) ? ess : 0.0f;
}

static void est_clear(orvs_pair_est_t *out)
{
    memset(out, 0, sizeof *out);
    out->noise_scale = 1.0f;
}

void orvs_demod_rectified(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b,
                          uint16_t sat_low, uint16_t sat_high, orvs_pair_est_t *out)
{
    pair_t p;
    est_clear(out);
    pair_scan(f, ch_a, ch_b, sat_low, sat_high, &p);
    float acc[2] = {0.0f, 0.0f};
    int64_t ts = 0;
    uint16_t nv = n_valid(f);
    for (uint16_t k = 0; k < nv; k++) {
        const orvs_sample_t *s = &f->s[k];
        int c = s->channel == ch_a ? 0 : (s->channel == ch_b ? 1 : -1);
        if (c < 0)
            continue;
        acc[c] += fabsf((float)s->value - p.c[c].mean);
        ts += (int64_t)s->t_ns - p.t_ref;
    }
    uint16_t ntot = (uint16_t)(p.c[0].n + p.c[1].n);
    for (int c = 0; c < 2; c++) {
        out->amp[c] = p.c[c].n ? acc[c] / (float)p.c[c].n : 0.0f;
        out->n[c] = p.c[c].n;
    }
    out->t_centre_ns = ntot ? (float)(p.t_ref + ts / (int64_t)ntot) : 0.0f;
    out->saturated = p.saturated;
}

/* The lock-in fit at freq; also the per-dimension variance v of the coefficient
 * noise (of the sum, = of the difference) and the samples used. */
static void lockin_core(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, float freq,
                        uint16_t sat_low, uint16_t sat_high, orvs_pair_est_t *out, float *v_out)
{
    pair_t p;
    est_clear(out);
    out->freq_hz = freq;
    pair_scan(f, ch_a, ch_b, sat_low, sat_high, &p);
    out->saturated = p.saturated;
    *v_out = 0.0f;
    if (p.c[0].n == 0u || p.c[1].n == 0u || !(freq > 0.0f) || !isfinite(freq))
        return;
    select_window(&p, freq);
    int nh = n_harmonics(&p, freq);
    float coef[2][NP_MAX];
    int64_t ts;
    uint16_t used[2];
    fit_pair(f, &p, freq, nh, coef, &ts, used);
    const int nd = 2 * nh;
    /* Template T = sum's harmonic coefficients; d = difference. */
    float T[NP_MAX], d[NP_MAX];
    float t2 = 0.0f, dd = 0.0f, dt = 0.0f;
    for (int k = 1; k <= nd; k++) {
        T[k] = coef[0][k] + coef[1][k];
        d[k] = coef[0][k] - coef[1][k];
        t2 += T[k] * T[k];
        dd += d[k] * d[k];
        dt += d[k] * T[k];
    }
    /* Noise: d's component orthogonal to T, q = d - alpha T, per harmonic. Formed
     * as a vector (not dd - dt^2/t2, which cancels catastrophically in float at
     * high SNR). Per harmonic because the noise is coloured: after stage 1's
     * low-pass the 3rd and 5th harmonics carry less noise than the fundamental,
     * and a pooled estimate understates the noise of the (mostly fundamental)
     * amplitudes. With f_h = |T_h|^2/|T|^2 and n_d independent of T (sum and
     * difference of two equal, independent noises), E|q_h|^2 = 2 v_h - f_h S,
     * S = sum_k f_k v_k: solved in closed form for v_h. */
    float eh[NH_MAX] = {0.0f, 0.0f, 0.0f}, fh[NH_MAX] = {0.0f, 0.0f, 0.0f};
    float vh[NH_MAX];
    float perp = dd;
    int dof = nd;
    int have_t = t2 > 1e-20f && isfinite(t2);
    float alpha = have_t ? dt / t2 : 0.0f;
    if (have_t) {
        perp = 0.0f;
        dof = nd - 1;
    }
    for (int h = 0; h < nh; h++) {
        int k = 1 + 2 * h;
        float q0 = d[k] - alpha * T[k], q1 = d[k + 1] - alpha * T[k + 1];
        eh[h] = q0 * q0 + q1 * q1;
        if (have_t) {
            fh[h] = (T[k] * T[k] + T[k + 1] * T[k + 1]) / t2;
            perp += eh[h];
        }
    }
    if (!have_t)
        perp = dd;
    if (!(perp >= 0.0f))
        perp = 0.0f;
    float m0 = used[0] ? (float)used[0] : 1.0f, m1 = used[1] ? (float)used[1] : 1.0f;
    float v = dof > 0 ? perp / (float)dof : 0.0f;
    /* Floor: ADC quantisation (1/12 count^2 per sample) sets the least noise. */
    float vq = (2.0f / m0 + 2.0f / m1) / 12.0f;
    if (!(v >= vq) || !isfinite(v))
        v = vq;
    {
        float sfe = 0.0f, sff = 0.0f;
        for (int h = 0; h < nh; h++) {
            sfe += fh[h] * eh[h];
            sff += fh[h] * fh[h];
        }
        float S = sfe / (2.0f - sff);  /* sff <= 1 */
        for (int h = 0; h < nh; h++) {
            vh[h] = 0.5f * (eh[h] + fh[h] * S);
            if (!(vh[h] >= vq) || !isfinite(vh[h]))
                vh[h] = vq;
        }
    }
    /* Matched-filter template: the fundamental as measured, each higher harmonic
     * shrunk by its own SNR (weight 1 - K v/|T_h|^2, floored at 0), so a harmonic
     * lost in noise does not dilute the projection at low SNR. */
    float tw[NP_MAX];
    float tw2 = 0.0f, pa = 0.0f, pb = 0.0f;
    for (int h = 0; h < nh; h++) {
        int k = 1 + 2 * h;
        float e = T[k] * T[k] + T[k + 1] * T[k + 1];
        float w = 1.0f;
        if (h > 0)
            w = e > WIENER_K * v ? 1.0f - WIENER_K * v / e : 0.0f;
        tw[k] = w * T[k];
        tw[k + 1] = w * T[k + 1];
    }
    for (int k = 1; k <= nd; k++) {
        tw2 += tw[k] * tw[k];
        pa += coef[0][k] * tw[k];
        pb += coef[1][k] * tw[k];
    }
    float s2 = 1.0f;  /* (|T'_1| / |T'|)^2: fundamental units */
    if (tw2 > 1e-20f && isfinite(tw2)) {
        float tw1 = tw[1] * tw[1] + tw[2] * tw[2];
        s2 = tw1 / tw2;
        float k = sqrtf(tw1) / tw2;  /* |T'_1| / |T'|^2 */
        out->amp[0] = pa * k;
        out->amp[1] = pb * k;
    }
    /* a cos(th) + b sin(th) = R cos(th + phase) with phase = atan2(-b, a) */
    out->phase_rad = (t2 > 1e-20f && isfinite(t2)) ? atan2f(-T[2], T[1]) : 0.0f;
    out->t_ref_ns = (uint32_t)p.t_ref;
    /* For the rectified estimator: the mean absolute deviation's derivative is
     * the sign of the signal, a square wave whose power is 8/(pi h)^2 in odd
     * harmonic h; the part above the highest fitted one gets its noise. */
    {
        float vr = 0.0f, wsum = 0.0f;
        for (int h = 0; h < nh; h++) {
            float w = 0.81057f / (float)(harm[h] * harm[h]);  /* 8/pi^2/h^2 */
            vr += w * vh[h];
            wsum += w;
        }
        vr += (1.0f - wsum) * vh[nh - 1];
        *v_out = isfinite(vr) && vr > 0.0f ? vr : v;
    }
    /* var(p_a + p_b) along the unit template: each harmonic's noise by its share
     * of the template; scaled to fundamental units. */
    float vp = vh[0];
    if (tw2 > 1e-20f && isfinite(tw2)) {
        vp = 0.0f;
        for (int h = 0; h < nh; h++) {
            int k = 1 + 2 * h;
            vp += vh[h] * (tw[k] * tw[k] + tw[k + 1] * tw[k + 1]) / tw2;
        }
    }
    out->noise_var = vp * s2;
    out->noise_scale = s2;
    out->n[0] = used[0];
    out->n[1] = used[1];
    uint16_t nu = (uint16_t)(used[0] + used[1]);
    out->t_centre_ns = nu ? (float)(p.t_ref + ts / (int64_t)nu) : 0.0f;
    for (int c = 0; c < 2; c++)
        if (!isfinite(out->amp[c]))
            out->amp[c] = 0.0f;
    if (!isfinite(out->noise_var) || !(out->noise_scale > 0.0f) || !isfinite(out->noise_scale)) {
        out->noise_var = vq;
        out->noise_scale = 1.0f;
    }
}

void orvs_demod_lockin(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, float freq_hz,
                       uint16_t sat_low, uint16_t sat_high, orvs_pair_est_t *out)
{
    float v;
    lockin_core(f, ch_a, ch_b, freq_hz, sat_low, sat_high, out, &v);
}

float orvs_demod_rectified_noise(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b,
                                 float freq_hz, orvs_pair_est_t *est)
{
    orvs_pair_est_t lk;
    float v;
    lockin_core(f, ch_a, ch_b, freq_hz, 0u, 0xFFFFu, &lk, &v);
    /* v = sigma^2 (2/m_a + 2/m_b); the mean absolute deviation of n samples has
     * variance ~ sigma^2 / n (its derivative is the sign of the signal). */
    float m0 = lk.n[0] ? (float)lk.n[0] : 1.0f, m1 = lk.n[1] ? (float)lk.n[1] : 1.0f;
    float n0 = est->n[0] ? (float)est->n[0] : 1.0f, n1 = est->n[1] ? (float)est->n[1] : 1.0f;
    float c = (1.0f / n0 + 1.0f / n1) / (2.0f / m0 + 2.0f / m1);
    float nv = v * c;
    est->noise_var = isfinite(nv) ? nv : 0.0f;
    est->noise_scale = 1.0f;
    est->freq_hz = freq_hz;
    float sum = lk.amp[0] + lk.amp[1];
    if (!(sum > 0.0f) || !(lk.noise_var > 0.0f) || !(est->noise_var > 0.0f))
        return 0.0f;
    /* sum * sqrt(noise_var / lk.noise_var) with both from the same v, which
     * cancels (the per-frame estimate has ~1 dof: it must not enter the
     * detection); measure.c divides by the smoothed noise. */
    float det = sum * sqrtf(c / lk.noise_scale);
    return isfinite(det) ? det : 0.0f;
}

/* Sum over pairs of the explained energy of the harmonic model at freq (all
 * samples): the least-squares (maximum-likelihood) frequency criterion. A
 * fundamental-only criterion, or the coefficient magnitude, is pulled off the
 * true frequency by the harmonics over a two-period window. */
static float track_power(const orvs_frame_t *f, const pair_t *pairs, uint8_t npairs, float freq)
{
    float pw = 0.0f;
    for (uint8_t i = 0; i < npairs; i++) {
        const pair_t *p = &pairs[i];
        if (p->c[0].n < 3u || p->c[1].n < 3u)
            continue;
        float coef[2][NP_MAX];
        int64_t ts;
        uint16_t used[2];
        int nh = n_harmonics(p, freq);
        if (nh > TRACK_HARMONICS)
            nh = TRACK_HARMONICS;  /* 1, 3, 5 place the peak well enough, at a third of the cost */
        pw += fit_pair(f, p, freq, nh, coef, &ts, used);
    }
    return isfinite(pw) ? pw : 0.0f;
}

/* Vertex of the parabola through (-1, pm), (0, p0), (1, pp), in [-1, 1]. */
static float vertex(float pm, float p0, float pp)
{
    float den = pm - 2.0f * p0 + pp;
    if (!(den < 0.0f))
        return 0.0f;
    float x = 0.5f * (pm - pp) / den;
    if (!(x >= -1.0f))
        return -1.0f;
    return x > 1.0f ? 1.0f : x;
}

float orvs_demod_track_freq_pairs(const orvs_frame_t *f, const uint8_t *ch, uint8_t npairs,
                                  float f0_hz, float tol, uint8_t npoints)
{
    pair_t pairs[2];
    if (npairs > 2u)
        npairs = 2u;
    if (!(f0_hz > 0.0f) || !isfinite(f0_hz) || !(tol > 0.0f) || !(tol < 1.0f))
        return f0_hz;
    for (uint8_t i = 0; i < npairs; i++) {
        pair_scan(f, ch[2 * i], ch[2 * i + 1], 0u, 0xFFFFu, &pairs[i]);
        pairs[i].c[0].ch = ch[2 * i];
        pairs[i].c[1].ch = ch[2 * i + 1];
    }
    if (npoints < 3u)
        npoints = 3u;
    if (npoints > 41u)
        npoints = 41u;
    if ((npoints & 1u) == 0u)
        npoints++;
    const float lo = f0_hz * (1.0f - tol), hi = f0_hz * (1.0f + tol);
    const float step = (hi - lo) / (float)(npoints - 1u);
    float pw[41];
    uint8_t best = 0u;
    for (uint8_t i = 0; i < npoints; i++) {
        pw[i] = track_power(f, pairs, npairs, lo + step * (float)i);
        if (pw[i] > pw[best])
            best = i;
    }
    if (!(pw[best] > 0.0f))
        return f0_hz;
    /* Parabola through the best point and its neighbours (at an edge: the three
     * points nearest it, so a peak between grid points near the edge is found). */
    uint8_t c = best < 1u ? 1u : (best > npoints - 2u ? (uint8_t)(npoints - 2u) : best);
    float fe = lo + step * (float)c + step * vertex(pw[c - 1u], pw[c], pw[c + 1u]);
    if (npoints > 3u) {
        /* Second pass on a 4x finer grid around the first estimate. */
        float s2 = 0.25f * step;
        float q0 = track_power(f, pairs, npairs, fe - s2);
        float q1 = track_power(f, pairs, npairs, fe);
        float q2 = track_power(f, pairs, npairs, fe + s2);
        if (q1 >= q0 && q1 >= q2)
            fe += s2 * vertex(q0, q1, q2);
        else
            fe += q0 > q2 ? -s2 : s2;
    }
    if (!(fe >= lo))
        fe = lo;
    if (fe > hi)
        fe = hi;
    return fe;
}

float orvs_demod_track_freq(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, float f0_hz,
                            float tol)
{
    const uint8_t ch[2] = {ch_a, ch_b};
    return orvs_demod_track_freq_pairs(f, ch, 1u, f0_hz, tol, (uint8_t)TRACK_POINTS);
}
