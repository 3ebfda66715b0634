/* multifit.c: the joint lock-in of several beacons on one channel pair (multi.h).
 *
 * Per channel one least-squares fit over all its samples (the whole window, each
 * at its true time) of an offset plus every beacon's usable odd harmonics; per
 * beacon, the pair's sum and difference over that beacon's coefficients as in
 * the one-beacon lock-in (demod.c), with the noise propagated through the joint
 * fit's covariance. Why, and the frequency plan it needs: core/README.md,
 * "Several beacons". The one-beacon measurement path does not use this file. */
#include "orvs/multi.h"

#include <math.h>
#include <stddef.h>
#include <string.h>
#include "fmath.h"
#include "harmfit.h"

#define MB_NB_MAX (ORVS_MB_MAX + 1)  /* the beacons and the guard comb */
#define MB_NP_MAX (1 + 2 * HF_NH_MAX * MB_NB_MAX)
#define TWO_PI 6.28318531f
#define SHRINK_K 6.0f      /* as demod.c's template: a noise-only harmonic stays out */
#define VAR_QUANT (1.0f / 12.0f)  /* one-count quantisation, per sample [counts^2] */

_Static_assert(ORVS_MB_NH == HF_NH_MAX && ORVS_MB_NP == MB_NP_MAX && ORVS_MB_BASES == MB_NB_MAX,
               "multi.h's orvs_mb_fit_t sizes follow harmfit.h");

typedef struct {
    int nb, np;
    int halves;  /* the window holds an even number of the lowest beacon's periods */
    int nh[MB_NB_MAX];
    int off[MB_NB_MAX];  /* first coefficient of the beacon in the joint vector */
    float omega[MB_NB_MAX];
} basis_t;

/* A beacon's usable harmonics at the pair's sampling: below 0.4 x the
 * per-channel rate (hf_n_harmonics' rule without its per-beacon sample count). */
static int usable_harmonics(float freq, float spacing_s)
{
    int nh = 1;
    while (nh < HF_NH_MAX && spacing_s > 0.0f && (float)hf_harm[nh] * freq * spacing_s < 0.48f)
        nh++;
    return nh;
}

static float chan_spacing_s(const hf_chan_t *q)
{
    if (q->n < 2u || q->t_last <= q->t_first)
        return 0.0f;
    return (float)(q->t_last - q->t_first) * 1e-9f / (float)(q->n - 1u);
}

/* Basis values from each beacon's phasor e^{i th}: {1, then per beacon cos h th,
 * sin h th}. */
static void basis_from(const basis_t *B, const float pr[], const float pi[], float b[MB_NP_MAX])
{
    b[0] = 1.0f;
    for (int k = 0; k < B->nb; k++) {
        const float zr = pr[k], zi = pi[k];
        float cr = zr, ci = zi;
        const float z2r = zr * zr - zi * zi, z2i = 2.0f * zr * zi;
        float *o = &b[B->off[k]];
        for (int h = 0; h < B->nh[k]; h++) {
            o[2 * h] = cr;
            o[2 * h + 1] = ci;
            const float nr = cr * z2r - ci * z2i, ni = cr * z2i + ci * z2r;
            cr = nr;
            ci = ni;
        }
    }
}

/* Basis values at sample time t [ns from t_ref]. */
static void basis_at(const basis_t *B, int64_t t_rel_ns, float b[MB_NP_MAX])
{
    float pr[MB_NB_MAX], pi[MB_NB_MAX];
    const float ts = (float)t_rel_ns * 1e-9f;
    for (int k = 0; k < B->nb; k++)
        fm_sincosf(B->omega[k] * ts, &pi[k], &pr[k]);
    basis_from(B, pr, pi, b);
}

/* Symmetric matrices and their Cholesky factors in packed lower-triangular
 * storage (row i, column j <= i), factored in place: the joint fit of four
 * beacons has 31 parameters, and two full 31 x 31 factors on the stack would
 * not fit the image's 8 KB stack block. */
#define MB_TRI ((MB_NP_MAX * (MB_NP_MAX + 1)) / 2)
#define TRI(i, j) ((i) * ((i) + 1) / 2 + (j))

/* In-place Cholesky with demod's tiny ridge; 0 when singular or not finite. */
static int chol(int np, float A[MB_TRI])
{
    for (int i = 0; i < np; i++) {
        for (int j = 0; j <= i; j++) {
            float s = A[TRI(i, j)];
            if (i == j)
                s += 1e-6f * s + 1e-12f;
            for (int k = 0; k < j; k++)
                s -= A[TRI(i, k)] * A[TRI(j, k)];
            if (i == j) {
                if (!(s > 0.0f) || !isfinite(s))
                    return 0;
                A[TRI(i, i)] = sqrtf(s);
            } else {
                A[TRI(i, j)] = s / A[TRI(j, j)];
            }
        }
    }
    return 1;
}

static void chol_solve(int np, const float L[MB_TRI], const float r[], float x[])
{
    float y[MB_NP_MAX];
    for (int i = 0; i < np; i++) {
        float s = r[i];
        for (int k = 0; k < i; k++)
            s -= L[TRI(i, k)] * y[k];
        y[i] = s / L[TRI(i, i)];
    }
    for (int i = np - 1; i >= 0; i--) {
        float s = y[i];
        for (int k = i + 1; k < np; k++)
            s -= L[TRI(k, i)] * x[k];
        x[i] = s / L[TRI(i, i)];
    }
}

typedef struct {
    float coef[MB_NP_MAX];
    const float *L;  /* its normal matrix's factor (the caller's buffer or the cache's) */
    int ok;
    uint16_t used;
    int64_t tsum;
    /* Shared fit (fit_pair_shared): coef rotated from the channel's own window
     * start to t_ref, per (cos, sin) pair starting at index i: rc[i], rs[i]. */
    uint8_t rotated;
    float rc[MB_NP_MAX], rs[MB_NP_MAX];
} chan_fit_t;

/* One channel's joint fit over its window in f. */
static void fit_chan(const orvs_frame_t *f, const hf_chan_t *q, int64_t t_ref, const basis_t *B,
                     chan_fit_t *cf, float M[MB_TRI])
{
    float r[MB_NP_MAX];
    const int np = B->np;
    memset(r, 0, sizeof r);
    memset(cf, 0, sizeof *cf);
    memset(M, 0, MB_TRI * sizeof M[0]);
    cf->L = M;  /* the normal matrix, factored in place */
    const uint16_t n = hf_n_valid(f);
    uint16_t occ = 0;
    for (uint16_t i = 0; i < n; i++) {
        const orvs_sample_t *s = &f->s[i];
        if (s->channel != q->ch)
            continue;
        const uint16_t j = occ++;
        if (j < q->skip || j >= (uint16_t)(q->skip + q->m))
            continue;  /* outside the fit window */
        float b[MB_NP_MAX];
        basis_at(B, (int64_t)s->t_ns - t_ref, b);
        const float y = (float)s->value - q->mean;
        for (int a = 0; a < np; a++) {
            r[a] += b[a] * y;
            float *row = &M[TRI(a, 0)];
            for (int c = 0; c <= a; c++)
                row[c] += b[a] * b[c];
        }
        cf->used++;
        cf->tsum += (int64_t)s->t_ns - t_ref;
    }
    if ((int)cf->used < 2 * np || !chol(np, M))
        return;
    chol_solve(np, M, r, cf->coef);
    cf->ok = 1;
    for (int a = 0; a < np; a++)
        if (!isfinite(cf->coef[a]))
            cf->ok = 0;
}

/* Coefficients x of the window-relative basis (phase 0 at the channel's first
 * window sample, t0 [ns from t_ref]) into cf's t_ref basis, the per-harmonic
 * rotations kept for the covariance; ok unless a coefficient is not finite. */
static void rotate_to_ref(const basis_t *B, int64_t t0, const float x[], chan_fit_t *cf)
{
    cf->coef[0] = x[0];
    cf->rotated = 1u;
    /* a cos(h w (t - t0)) + b sin(...) in the basis of h w (t - t_ref):
     * d = -h w t0, (a, b) -> (a cos d + b sin d, -a sin d + b cos d) */
    for (int k = 0; k < B->nb; k++) {
        float sd, cd;
        fm_sincosf(-B->omega[k] * ((float)t0 * 1e-9f), &sd, &cd);
        const float s2 = 2.0f * sd * cd, c2 = cd * cd - sd * sd;
        float hc = cd, hs = sd;  /* harmonic h = 1, 3, 5: times e^{2 i d} */
        for (int h = 0; h < B->nh[k]; h++) {
            const int i = B->off[k] + 2 * h;
            cf->rc[i] = hc;
            cf->rs[i] = hs;
            cf->coef[i] = x[i] * hc + x[i + 1] * hs;
            cf->coef[i + 1] = -x[i] * hs + x[i + 1] * hc;
            const float nc = hc * c2 - hs * s2, ns = hc * s2 + hs * c2;
            hc = nc;
            hs = ns;
        }
    }
    cf->ok = 1;
    for (int a = 0; a < B->np; a++)
        if (!isfinite(cf->coef[a]))
            cf->ok = 0;
}

/* rotate_to_ref with the rotations kept in g per channel c of the pair: a
 * channel's window start relative to t_ref is the same frame after frame (and
 * for both axes of the simultaneous plan), so its sines and cosines are reused
 * while t0 stays (and until the factorisation is rebuilt). */
static void rotate_cached(const basis_t *B, int64_t t0, const float x[], chan_fit_t *cf,
                          orvs_mb_fit_t *g, int c)
{
    if (!g->rot_valid[c] || g->rot_t0[c] != t0) {
        rotate_to_ref(B, t0, x, cf);  /* the coefficients, and cf->rc / rs kept */
        memcpy(g->rot_c[c], cf->rc, sizeof g->rot_c[c]);
        memcpy(g->rot_s[c], cf->rs, sizeof g->rot_s[c]);
        g->rot_t0[c] = t0;
        g->rot_valid[c] = 1u;
        return;
    }
    cf->coef[0] = x[0];
    cf->rotated = 1u;
    cf->ok = isfinite(x[0]);
    for (int k = 0; k < B->nb; k++)
        for (int h = 0; h < B->nh[k]; h++) {
            const int i = B->off[k] + 2 * h;
            const float hc = g->rot_c[c][i], hs = g->rot_s[c][i];
            cf->coef[i] = x[i] * hc + x[i + 1] * hs;
            cf->coef[i + 1] = -x[i] * hs + x[i + 1] * hc;
            if (!isfinite(cf->coef[i]) || !isfinite(cf->coef[i + 1]))
                cf->ok = 0;
        }
}

/* Both channels of a pair uniformly sampled at the same step over windows of
 * the same length (the simultaneous plan): in each channel's window-relative
 * basis (phases from its own first window sample) the normal matrix is the same,
 * so it is summed and factored once and the two right-hand sides accumulated in
 * one pass over the window; each channel's coefficients are then rotated to the
 * t_ref basis. Same least-squares solution as fit_chan's, for half the work. */
static void fit_pair_shared(const orvs_frame_t *f, const hf_pair_t *p, const basis_t *B,
                            chan_fit_t cf[2], float M[MB_TRI])
{
    float r[2][MB_NP_MAX];
    const int np = B->np;
    memset(r, 0, sizeof r);
    memset(cf, 0, 2 * sizeof *cf);
    memset(M, 0, MB_TRI * sizeof M[0]);
    cf[0].L = cf[1].L = M;
    const hf_chan_t *qa = &p->c[0], *qb = &p->c[1];
    const uint16_t m = qa->m;
    const uint32_t step = qa->step_ns;
    const orvs_sample_t *sa = &f->s[qa->first_idx + (uint32_t)qa->skip * qa->idx_stride];
    const orvs_sample_t *sb = &f->s[qb->first_idx + (uint32_t)qb->skip * qb->idx_stride];
    /* the window's basis by rotation: z_j = z_{j-1} e^{i w step}, renormalised */
    float zr[MB_NB_MAX], zi[MB_NB_MAX], wr[MB_NB_MAX], wi[MB_NB_MAX];
    for (int k = 0; k < B->nb; k++) {
        zr[k] = 1.0f;
        zi[k] = 0.0f;
        fm_sincosf(B->omega[k] * ((float)step * 1e-9f), &wi[k], &wr[k]);
    }
    for (uint16_t j = 0; j < m; j++) {
        float b[MB_NP_MAX];
        basis_from(B, zr, zi, b);
        for (int k = 0; k < B->nb; k++) {
            const float nr = zr[k] * wr[k] - zi[k] * wi[k], ni = zr[k] * wi[k] + zi[k] * wr[k];
            const float g = 1.5f - 0.5f * (nr * nr + ni * ni);  /* keep |z| = 1 */
            zr[k] = nr * g;
            zi[k] = ni * g;
        }
        const float ya = (float)sa[(uint32_t)j * qa->idx_stride].value - qa->mean;
        const float yb = (float)sb[(uint32_t)j * qb->idx_stride].value - qb->mean;
        for (int a = 0; a < np; a++) {
            r[0][a] += b[a] * ya;
            r[1][a] += b[a] * yb;
            float *row = &M[TRI(a, 0)];
            for (int c = 0; c <= a; c++)
                row[c] += b[a] * b[c];
        }
    }
    if ((int)m < 2 * np || !chol(np, M))
        return;
    for (int c = 0; c < 2; c++) {
        const hf_chan_t *q = &p->c[c];
        const int64_t t0 = (int64_t)q->t_first + (int64_t)q->skip * (int64_t)step - p->t_ref;
        cf[c].used = m;
        cf[c].tsum = (int64_t)m * t0 + (int64_t)step * ((int64_t)m * (m - 1) / 2);
        float x[MB_NP_MAX];
        chol_solve(np, M, r[c], x);
        rotate_to_ref(B, t0, x, &cf[c]);
    }
}

/* Rows off .. off + nd - 1 of column col of M^-1 from its factor L, into W[.][j]:
 * the forward pass starts at col (e_col's leading zeros stay zero) and the back
 * pass stops at off (the rows above are not needed). */
static void inverse_column(int np, const float L[MB_TRI], int off, int col, int nd,
                           float W[][2 * HF_NH_MAX], int j)
{
    float y[MB_NP_MAX], x[MB_NP_MAX];
    for (int i = col; i < np; i++) {
        float s = (i == col) ? 1.0f : 0.0f;
        const float *row = &L[TRI(i, 0)];
        for (int k = col; k < i; k++)
            s -= row[k] * y[k];
        y[i] = s / row[i];
    }
    for (int i = 0; i < col; i++)
        y[i] = 0.0f;
    for (int i = np - 1; i >= off; i--) {
        float s = y[i];
        for (int k = i + 1; k < np; k++)
            s -= L[TRI(k, i)] * x[k];
        x[i] = s / L[TRI(i, i)];
    }
    for (int i = 0; i < nd; i++)
        W[i][j] = x[off + i];
}

/* M^-1 from its Cholesky factor L (packed, inverted in place to L^-1: column
 * by column, each from the original columns to its right), then M^-1 =
 * L^-T L^-1 into Minv (row-major, leading dimension ld): np^3 / 3 products
 * instead of the np^3 of solving for each column. */
static void inverse_full(int np, float L[MB_TRI], float *Minv, int ld)
{
    for (int j = 0; j < np; j++) {
        float col[MB_NP_MAX];
        col[j] = 1.0f / L[TRI(j, j)];
        for (int i = j + 1; i < np; i++) {
            const float *row = &L[TRI(i, 0)];
            float s = 0.0f;
            for (int k = j; k < i; k++)
                s += row[k] * col[k];
            col[i] = -s / row[i];
        }
        for (int i = j; i < np; i++)
            L[TRI(i, j)] = col[i];
    }
    for (int i = 0; i < np; i++)
        for (int j = 0; j <= i; j++) {
            float s = 0.0f;
            for (int k = i; k < np; k++)
                s += L[TRI(k, i)] * L[TRI(k, j)];
            Minv[i * ld + j] = s;
            Minv[j * ld + i] = s;
        }
}

/* C += R W R^T for a channel fitted in its window basis and rotated to t_ref
 * (R block diagonal: [[c, s], [-s, c]] per harmonic). */
static void add_rotated(const chan_fit_t *cf, int off, int nd, const float (*W)[2 * HF_NH_MAX],
                        float C[][2 * HF_NH_MAX])
{
    float RW[2 * HF_NH_MAX][2 * HF_NH_MAX];
    for (int i = 0; i < nd; i += 2) {
        const float rc = cf->rc[off + i], rs = cf->rs[off + i];
        for (int j = 0; j < nd; j++) {
            RW[i][j] = rc * W[i][j] + rs * W[i + 1][j];
            RW[i + 1][j] = -rs * W[i][j] + rc * W[i + 1][j];
        }
    }
    for (int j = 0; j < nd; j += 2) {
        const float rc = cf->rc[off + j], rs = cf->rs[off + j];
        for (int i = 0; i < nd; i++) {
            C[i][j] += rc * RW[i][j] + rs * RW[i][j + 1];
            C[i][j + 1] += -rs * RW[i][j] + rc * RW[i][j + 1];
        }
    }
}

static void zero_block(int nd, float C[][2 * HF_NH_MAX])
{
    for (int j = 0; j < nd; j++)
        for (int i = 0; i < nd; i++)
            C[i][j] = 0.0f;
}

/* C = block of (M_a^-1 + M_b^-1) over coefficients off .. off + nd - 1, from
 * each channel's factor (the general path). */
static void cov_block(const chan_fit_t cf[2], int np, int off, int nd, float C[][2 * HF_NH_MAX])
{
    zero_block(nd, C);
    float W[2 * HF_NH_MAX][2 * HF_NH_MAX];
    for (int c = 0; c < 2; c++) {
        if (c == 0 || !cf[c].rotated) {  /* a shared fit: one inverse for both */
            for (int j = 0; j < nd; j++)
                inverse_column(np, cf[c].L, off, off + j, nd, W, j);
        }
        if (!cf[c].rotated) {
            for (int j = 0; j < nd; j++)
                for (int i = 0; i < nd; i++)
                    C[i][j] += W[i][j];
            continue;
        }
        add_rotated(&cf[c], off, nd, (const float (*)[2 * HF_NH_MAX])W, C);
    }
}

static float quad_form(const float C[][2 * HF_NH_MAX], const float u[], int nd)
{
    float s = 0.0f;
    for (int i = 0; i < nd; i++)
        for (int j = 0; j < nd; j++)
            s += u[i] * C[i][j] * u[j];
    return s;
}

/* One beacon's amplitudes and noise from the two channels' joint coefficients. */
/* C: the beacon's coefficient covariance block (cov_block, or the cached fit's W). */
static float beacon_estimate(const chan_fit_t cf[2], const basis_t *B, int k,
                             const float C[][2 * HF_NH_MAX], orvs_pair_est_t *o)
{
    const int off = B->off[k], nh = B->nh[k], nd = 2 * nh;
    float T[2 * HF_NH_MAX], D[2 * HF_NH_MAX];
    float t2 = 0.0f;
    for (int i = 0; i < nd; i++) {
        T[i] = cf[0].coef[off + i] + cf[1].coef[off + i];
        D[i] = cf[0].coef[off + i] - cf[1].coef[off + i];
        t2 += T[i] * T[i];
    }
    const float t1 = sqrtf(T[0] * T[0] + T[1] * T[1]);
    if (!(t2 > 1e-20f) || !isfinite(t2) || !(t1 > 0.0f))
        return 0.0f;

    /* Per-sample noise variance of one channel from the fundamental's difference
     * orthogonal to the sum's fundamental: pure noise whatever the waveform and
     * phase (demod.c's argument); the fundamental's alone because the noise is
     * coloured (the 3rd and 5th carry less after stage 1's low-pass). */
    const float ur = T[0] / t1, ui = T[1] / t1;
    const float qp = -ui * D[0] + ur * D[1];           /* D_1 across T_1 */
    const float cperp = ui * ui * C[0][0] - 2.0f * ui * ur * C[0][1] + ur * ur * C[1][1];
    float var = (cperp > 0.0f) ? qp * qp / cperp : 0.0f;
    if (!(var >= VAR_QUANT) || !isfinite(var))
        var = VAR_QUANT;

    /* Template: each harmonic shrunk by its own SNR (demod.c's rule). */
    float u[2 * HF_NH_MAX];
    float tu = 0.0f, uu = 0.0f;
    for (int h = 0; h < nh; h++) {
        const float th2 = T[2 * h] * T[2 * h] + T[2 * h + 1] * T[2 * h + 1];
        const float vh = var * (C[2 * h][2 * h] + C[2 * h + 1][2 * h + 1]);
        float w = (th2 > 0.0f) ? 1.0f - SHRINK_K * vh / th2 : 0.0f;
        if (h == 0 || !(w > 0.0f))
            w = (h == 0) ? 1.0f : 0.0f;
        u[2 * h] = w * T[2 * h];
        u[2 * h + 1] = w * T[2 * h + 1];
    }
    for (int i = 0; i < nd; i++) {
        tu += T[i] * u[i];
        uu += u[i] * u[i];
    }
    if (!(tu > 0.0f) || !(uu > 0.0f))
        return var;
    const float s = t1 / tu;  /* A_a + A_b = |T_1| */
    for (int c = 0; c < 2; c++) {
        float p = 0.0f;
        for (int i = 0; i < nd; i++)
            p += cf[c].coef[off + i] * u[i];
        o->amp[c] = p * s;
    }
    o->noise_var = s * s * var * quad_form(C, u, nd);
    o->noise_scale = s * s * uu;
    o->phase_rad = fm_atan2f(-T[1], T[0]);
    for (int c = 0; c < 2; c++)
        if (!isfinite(o->amp[c]))
            o->amp[c] = 0.0f;
    if (!isfinite(o->noise_var) || !(o->noise_scale > 0.0f) || !isfinite(o->noise_scale)) {
        o->noise_var = VAR_QUANT;
        o->noise_scale = 1.0f;
    }
    return var;
}

/* Largest power of the guard comb's harmonics in the pair sum, scaled so that its
 * mean in noise alone is the per-sample noise variance of one channel [counts^2]. */
static float guard_power(const chan_fit_t cf[2], const basis_t *B, int k,
                         const float C[][2 * HF_NH_MAX])
{
    const int off = B->off[k], nh = B->nh[k];
    float best = 0.0f;
    for (int h = 0; h < nh; h++) {
        const float gr = cf[0].coef[off + 2 * h] + cf[1].coef[off + 2 * h];
        const float gi = cf[0].coef[off + 2 * h + 1] + cf[1].coef[off + 2 * h + 1];
        const float v = 0.5f * (C[2 * h][2 * h] + C[2 * h + 1][2 * h + 1]);
        const float q = (v > 0.0f) ? 0.5f * (gr * gr + gi * gi) / v : 0.0f;
        if (q > best && isfinite(q))
            best = q;
    }
    return best;
}


/* G(th) = sum_{j=0}^{m-1} e^{i th j} = e^{i th (m-1)/2} sin(m th/2) / sin(th/2)
 * (m e^{i th (m-1)/2} where th is a multiple of 2 pi). */
static void geom_sum(float th, uint16_t m, float *re, float *im)
{
    float sh, ch, sm, cm, sp, cp;
    fm_sincosf(0.5f * th, &sh, &ch);
    fm_sincosf(0.5f * th * (float)m, &sm, &cm);
    fm_sincosf(0.5f * th * (float)(m - 1u), &sp, &cp);
    const float a = fabsf(sh) > 1e-6f ? sm / sh : (float)m * (ch * cm >= 0.0f ? 1.0f : -1.0f);
    *re = a * cp;
    *im = a * sp;
}

/* The normal matrix of the window basis {1, cos th_L j, sin th_L j: every line
 * L = (basis entry, harmonic)}, j = 0 .. m-1, in closed form into packed M:
 * every product of two lines is a sum of cos/sin of (th_1 -/+ th_2) j, and
 * each such sum a geometric series (geom_sum). Same matrix as summing the
 * basis products sample by sample (fit_pair_shared) up to float rounding, for
 * ~L^2 phasor pairs instead of m L^2 / 2 products (a rebuild of four beacons:
 * ~450k -> ~40k ARM instructions). */
static void gram_closed_multi(const basis_t *B, uint16_t m, uint32_t step, float M[MB_TRI])
{
    float th[MB_NP_MAX];
    int ci[MB_NP_MAX];
    int nl = 0;
    for (int k = 0; k < B->nb; k++)
        for (int h = 0; h < B->nh[k]; h++) {
            th[nl] = (float)hf_harm[h] * B->omega[k] * ((float)step * 1e-9f);
            ci[nl] = B->off[k] + 2 * h;
            nl++;
        }
    M[TRI(0, 0)] = (float)m;
    for (int a = 0; a < nl; a++) {
        float gr, gi;
        geom_sum(th[a], m, &gr, &gi);
        M[TRI(ci[a], 0)] = gr;
        M[TRI(ci[a] + 1, 0)] = gi;
        for (int b = 0; b <= a; b++) {
            float pr, pi, dr, di;  /* G(th_a + th_b), G(th_a - th_b) */
            geom_sum(th[a] + th[b], m, &pr, &pi);
            if (a == b) {
                dr = (float)m;
                di = 0.0f;
            } else {
                geom_sum(th[a] - th[b], m, &dr, &di);
            }
            const int ca = ci[a], sa = ci[a] + 1, cb = ci[b], sb = ci[b] + 1;
            /* rows ca, sa >= columns cb, sb (lines ordered as the basis) */
            M[TRI(ca, cb)] = 0.5f * (dr + pr);  /* cos a cos b */
            M[TRI(sa, sb)] = 0.5f * (dr - pr);  /* sin a sin b */
            M[TRI(sa, cb)] = 0.5f * (pi + di);  /* sin a cos b */
            if (a != b)
                M[TRI(ca, sb)] = 0.5f * (pi - di);  /* cos a sin b */
        }
    }
}

/* The fit's window-basis constants for B over m samples every step_ns (the
 * cached path): the normal matrix in closed form (gram_closed_multi), factored;
 * its inverse and each basis entry's block of it; per harmonic line the
 * Goertzel constants. */
static void fit_build(const basis_t *B, uint16_t m, uint32_t step, orvs_mb_fit_t *g)
{
    const int np = B->np;
    memset(g, 0, offsetof(orvs_mb_fit_t, rebuilds));
    g->valid = 1u;
    g->nb = (uint8_t)B->nb;
    g->np = (uint8_t)np;
    g->m = m;
    g->step_ns = step;
    for (int k = 0; k < B->nb; k++) {
        g->nh[k] = (uint8_t)B->nh[k];
        g->off[k] = (uint8_t)B->off[k];
        g->omega[k] = B->omega[k];
    }
    gram_closed_multi(B, m, step, g->L);
    g->rebuilds++;
    if ((int)m < 2 * np || !chol(np, g->L))
        return;
    /* the whole inverse, column by column (the solve is then one pass over it),
     * and each basis entry's diagonal block of it */
    inverse_full(np, g->L, g->Minv, ORVS_MB_NP);
    for (int k = 0; k < B->nb; k++) {
        const int nd = 2 * B->nh[k];
        /* the pair's covariance block M_a^-1 + M_b^-1 = 2 M^-1, left in the window
         * basis: each channel's is R M^-1 R^T with R its rotation to t_ref, and
         * over whole periods every harmonic's 2 x 2 block of M^-1 is (2/m) I up to
         * the lines' offsets from their bins (the tracked drift: ~1e-4), where a
         * rotation changes nothing; so the per-frame rotation (add_rotated) is
         * not needed on this path */
        for (int i = 0; i < nd; i++)
            for (int j = 0; j < nd; j++)
                g->W[k][i][j] = 2.0f * g->Minv[(B->off[k] + i) * ORVS_MB_NP + B->off[k] + j];
        for (int h = 0; h < B->nh[k]; h++) {
            /* line h w step; Reinsch's form by the sign of its cosine (both
             * forms keep the small terms that 2 cos ~ +/-2 loses in float) */
            const float ph = (float)hf_harm[h] * B->omega[k] * ((float)step * 1e-9f);
            float sp, cp, sh, ch, se, ce;
            fm_sincosf(ph, &sp, &cp);
            fm_sincosf(0.5f * ph, &sh, &ch);
            fm_sincosf(ph * (float)(m - 1u), &se, &ce);
            g->g_c[k][h] = cp;
            g->g_s[k][h] = sp;
            g->g_er[k][h] = ce;
            g->g_ei[k][h] = se;
            g->g_form[k][h] = cp > 0.0f ? 1u : 2u;
            if (h == 0) {  /* e^{i ph (m/2 - 1)}: the first half's closing (switch_stat) */
                float sq, cq;
                fm_sincosf(ph * (float)(m / 2u - 1u), &sq, &cq);
                g->g_hr[k] = cq;
                g->g_hi[k] = sq;
            }
            g->g_lam[k][h] = cp > 0.0f ? -4.0f * sh * sh : 4.0f * ch * ch;
        }
    }
    g->ok = 1u;
}

static int fit_matches(const basis_t *B, uint16_t m, uint32_t step, const orvs_mb_fit_t *g)
{
    if (!g->valid || g->nb != (uint8_t)B->nb || g->np != (uint8_t)B->np || g->m != m ||
        g->step_ns != step)
        return 0;
    for (int k = 0; k < B->nb; k++)
        if (g->nh[k] != (uint8_t)B->nh[k] || g->omega[k] != B->omega[k])
            return 0;
    return 1;
}

/* One line's Goertzel sums closed: A = u_{m-1} - e^{i ph} u_{m-2} (its real part
 * without the cancellation of u - cos ph u2), the sum = e^{i ph (m-1)} A. */
/* The fundamental's Goertzel state after n samples closed with er + i ei =
 * e^{i ph (n-1)}: out = {Re, Im} of its sum over those n samples. */
static void line_close_at(const orvs_mb_fit_t *g, int k, float u, float d, float er, float ei,
                          float out[2])
{
    const float lam = g->g_lam[k][0];
    const int f1 = g->g_form[k][0] == 1u;
    const float u2 = f1 ? u - d : d - u;
    const float Ar = f1 ? -0.5f * lam * u + g->g_c[k][0] * d : 0.5f * lam * u - g->g_c[k][0] * d;
    const float Ai = -g->g_s[k][0] * u2;
    out[0] = er * Ar - ei * Ai;
    out[1] = er * Ai + ei * Ar;
}

static void line_close(const orvs_mb_fit_t *g, int k, int h, float u, float d, float r[])
{
    const float lam = g->g_lam[k][h];
    const int f1 = g->g_form[k][h] == 1u;
    const float u2 = f1 ? u - d : d - u;  /* u_{m-2} */
    const float Ar = f1 ? -0.5f * lam * u + g->g_c[k][h] * d : 0.5f * lam * u - g->g_c[k][h] * d;
    const float Ai = -g->g_s[k][h] * u2;
    const float er = g->g_er[k][h], ei = g->g_ei[k][h];
    const int i = g->off[k] + 2 * h;
    r[i] = er * Ar - ei * Ai;
    r[i + 1] = er * Ai + ei * Ar;
}

/* Goertzel's recurrence in Reinsch's form over the samples j0 .. j1-1 of both
 * channels (yy interleaved a0 b0 a1 b1 ...), state (u, d) per channel carried
 * in and out; two samples per pass (loop overhead). Plain multiply and add, not
 * fused: on the M4 VFMA takes 3 cycles, VMUL + VADD 2. */
static inline void goertzel_span(float lam, int form1, const float *yy, uint16_t j0, uint16_t j1,
                                 float st[4])
{
    float ua = st[0], da = st[1], ub = st[2], db = st[3];
    const float *y = yy + 2u * j0;
    const float *end2 = y + 2u * ((uint32_t)(j1 - j0) & ~1u), *end = yy + 2u * j1;
    if (form1) {
        for (; y != end2; y += 4) {
            da = lam * ua + da + y[0];
            ua = da + ua;
            db = lam * ub + db + y[1];
            ub = db + ub;
            da = lam * ua + da + y[2];
            ua = da + ua;
            db = lam * ub + db + y[3];
            ub = db + ub;
        }
        for (; y != end; y += 2) {
            da = lam * ua + da + y[0];
            ua = da + ua;
            db = lam * ub + db + y[1];
            ub = db + ub;
        }
    } else {
        for (; y != end2; y += 4) {
            da = lam * ua - da + y[0];
            ua = da - ua;
            db = lam * ub - db + y[1];
            ub = db - ub;
            da = lam * ua - da + y[2];
            ua = da - ua;
            db = lam * ub - db + y[3];
            ub = db - ub;
        }
        for (; y != end; y += 2) {
            da = lam * ua - da + y[0];
            ua = da - ua;
            db = lam * ub - db + y[1];
            ub = db - ub;
        }
    }
    st[0] = ua;
    st[1] = da;
    st[2] = ub;
    st[3] = db;
}

/* sum_j y_j {cos, sin}(h w step j) over the window for every line of g and both
 * channels (yy: their samples interleaved), by Goertzel's recurrence (one
 * multiply, three adds per sample, line and channel; the two channels share a
 * pass), into the window-basis right-hand sides ra, rb ([0], the window's sum,
 * is the caller's: from the scan's integer sums). With
 * half != NULL, also each beacon's fundamental over the first m/2 samples
 * (half[k] = {Re a, Im a, Re b, Im b}: the switch test's S1, same pass). */
static void fit_rhs2(const orvs_mb_fit_t *g, const float *yy, uint16_t m, float ra[MB_NP_MAX],
                     float rb[MB_NP_MAX], float half[][4])
{
    const uint16_t mh = (uint16_t)(m / 2u);
    for (int k = 0; k < g->nb; k++) {
        for (int h = 0; h < g->nh[k]; h++) {
            const float lam = g->g_lam[k][h];
            const int form1 = g->g_form[k][h] == 1u;
            float st[4] = {0.0f, 0.0f, 0.0f, 0.0f};
            if (h == 0 && half != NULL) {
                goertzel_span(lam, form1, yy, 0u, mh, st);
                line_close_at(g, k, st[0], st[1], g->g_hr[k], g->g_hi[k], &half[k][0]);
                line_close_at(g, k, st[2], st[3], g->g_hr[k], g->g_hi[k], &half[k][2]);
                goertzel_span(lam, form1, yy, mh, m, st);
            } else {
                goertzel_span(lam, form1, yy, 0u, m, st);
            }
            line_close(g, k, h, st[0], st[1], ra);
            line_close(g, k, h, st[2], st[3], rb);
        }
    }
}

/* The switch test (the loop's identity guard, README "Identity"): each beacon's
 * fundamental summed over the window's first half, S1, against the whole
 * window's S. Over an even number of the lowest beacon's periods every beacon
 * has whole periods in each half, so a steady beacon gives S = 2 S1 and
 * D = S - 2 S1 is noise alone (E|D|^2 = m sigma^2 per channel); a beacon that
 * switches on or off inside the window gives |D| ~ its amplitude. Returns
 * max over beacons of (|D_a|^2 + |D_b|^2) / (2 m) [counts^2]: in a steady window
 * chi2(4)/4 times one channel's per-sample noise variance. */
static float switch_stat(const orvs_mb_fit_t *g, uint16_t m, const float ra[], const float rb[],
                         const float half[][4])
{
    float best = 0.0f;
    for (int k = 0; k < g->nb; k++) {
        const int i = g->off[k];
        const float d0 = ra[i] - 2.0f * half[k][0], d1 = ra[i + 1] - 2.0f * half[k][1];
        const float d2 = rb[i] - 2.0f * half[k][2], d3 = rb[i + 1] - 2.0f * half[k][3];
        const float q = (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) / (2.0f * (float)m);
        if (q > best && isfinite(q))
            best = q;
    }
    return best;
}

/* The cached path's fit of both channels (uniform, strided, same step and m):
 * both right-hand sides in one pass, the coefficients x = M^-1 r by the cached
 * inverse (one pass over it for both channels), rotated to t_ref. */
static float fit_pair_cached(const orvs_frame_t *f, const hf_pair_t *p, const basis_t *B,
                             orvs_mb_fit_t *g, chan_fit_t cf[2])
{
    const int np = B->np;
    const uint16_t m = p->c[0].m;
    const uint32_t step = p->c[0].step_ns;
    float y[2 * ORVS_MB_WIN_MAX];  /* the two channels' samples interleaved */
    {
        const hf_chan_t *qa = &p->c[0], *qb = &p->c[1];
        const orvs_sample_t *sa = &f->s[qa->first_idx + (uint32_t)qa->skip * qa->idx_stride];
        const orvs_sample_t *sb = &f->s[qb->first_idx + (uint32_t)qb->skip * qb->idx_stride];
        const uint32_t da = qa->idx_stride, db = qb->idx_stride;
        const float ma = qa->mean, mb = qb->mean;
        float *yp = y;
        for (uint16_t j = 0; j < m; j++, sa += da, sb += db, yp += 2) {
            yp[0] = (float)sa->value - ma;
            yp[1] = (float)sb->value - mb;
        }
    }
    float r[2][MB_NP_MAX], x[2][MB_NP_MAX];
    float half[MB_NB_MAX][4];
    /* the offset's right-hand side, sum (value - mean) over the window: the
     * scan's integer sum less the few samples outside the window (no pass) */
    for (int c = 0; c < 2; c++) {
        const hf_chan_t *q = &p->c[c];
        uint32_t sw = q->sum;
        const orvs_sample_t *s0 = &f->s[q->first_idx];
        for (uint16_t j = 0; j < q->skip; j++)
            sw -= s0[(uint32_t)j * q->idx_stride].value;
        for (uint32_t j = (uint32_t)q->skip + m; j < q->n; j++)
            sw -= s0[j * q->idx_stride].value;
        r[c][0] = (float)sw - (float)m * q->mean;
    }
    fit_rhs2(g, y, m, r[0], r[1], B->halves ? half : NULL);
    const float sw = B->halves ? switch_stat(g, m, r[0], r[1], (const float (*)[4])half) : 0.0f;
    /* two rows per pass: each r element loaded once for four products */
    int i = 0;
    for (; i + 1 < np; i += 2) {
        const float *row = &g->Minv[i * ORVS_MB_NP], *row2 = row + ORVS_MB_NP;
        float xa = 0.0f, xb = 0.0f, xa2 = 0.0f, xb2 = 0.0f;
        for (int j = 0; j < np; j++) {
            const float ra = r[0][j], rb = r[1][j];
            xa += row[j] * ra;
            xb += row[j] * rb;
            xa2 += row2[j] * ra;
            xb2 += row2[j] * rb;
        }
        x[0][i] = xa;
        x[1][i] = xb;
        x[0][i + 1] = xa2;
        x[1][i + 1] = xb2;
    }
    for (; i < np; i++) {
        const float *row = &g->Minv[i * ORVS_MB_NP];
        float xa = 0.0f, xb = 0.0f;
        for (int j = 0; j < np; j++) {
            xa += row[j] * r[0][j];
            xb += row[j] * r[1][j];
        }
        x[0][i] = xa;
        x[1][i] = xb;
    }
    for (int c = 0; c < 2; c++) {
        const hf_chan_t *q = &p->c[c];
        const int64_t t0 = (int64_t)q->t_first + (int64_t)q->skip * (int64_t)step - p->t_ref;
        cf[c].L = NULL;  /* the cache's inverse is used instead (no memset: rotate_to_ref
                            writes every coefficient of the basis) */
        cf[c].used = m;
        cf[c].tsum = (int64_t)m * t0 + (int64_t)step * ((int64_t)m * (m - 1) / 2);
        rotate_cached(B, t0, x[c], &cf[c], g, c);
    }
    return sw;
}

/* What both entry points share: the pair's scan, every beacon's basis entry
 * (map[k] its index, -1 when the beacon cannot be fitted), the window (whole
 * periods of the lowest beacon) and the guard comb (*guard its index or -1);
 * p: the pair's scan (hf_pair_scan or hf_pair_from_scan), its window set here.
 * Returns 0 when nothing can be fitted (out[] then cleared estimates). */
static int setup(int n_beacons, const float freqs_hz[], orvs_pair_est_t out[], hf_pair_t *p,
                 basis_t *B, int map[], int *guard, int with_guard)
{
    for (int k = 0; k < n_beacons; k++) {
        memset(&out[k], 0, sizeof out[k]);
        out[k].freq_hz = freqs_hz[k];
        out[k].noise_scale = 1.0f;
        out[k].saturated = p->saturated;
        out[k].t_ref_ns = (uint32_t)p->t_ref;
    }
    *guard = -1;
    if (p->c[0].n == 0u || p->c[1].n == 0u)
        return 0;
    float d0 = chan_spacing_s(&p->c[0]), d1 = chan_spacing_s(&p->c[1]);
    const float d = d0 > d1 ? d0 : d1;
    memset(B, 0, sizeof *B);
    B->np = 1;
    for (int k = 0; k < n_beacons; k++) {
        map[k] = -1;
        const float fq = freqs_hz[k];
        if (!(fq > 0.0f) || !isfinite(fq) || !(d > 0.0f) || !(fq * d < 0.4f))
            continue;
        map[k] = B->nb;
        B->nh[B->nb] = usable_harmonics(fq, d);
        B->off[B->nb] = B->np;
        B->omega[B->nb] = TWO_PI * fq;
        B->np += 2 * B->nh[B->nb];
        B->nb++;
    }
    if (B->nb == 0)
        return 0;
    /* Window: whole periods of the lowest beacon. With a plan locked to the
     * per-channel rate (README, "Several beacons") every beacon's lines, aliases
     * included, are then orthogonal over it. */
    float fmin = 0.0f;
    for (int k = 0; k < n_beacons; k++)
        if (map[k] >= 0 && (fmin == 0.0f || freqs_hz[k] < fmin))
            fmin = freqs_hz[k];
    hf_select_window(p, fmin);
    /* Guard comb: odd multiples of fmin / 2, between every beacon's lines and, over
     * an even number of fmin periods, orthogonal to them. A stationary window
     * leaves it at the noise; a beacon switching on or off inside the window
     * spreads sidebands into it (README, "Identity"). */
    const float per = (float)p->c[0].m * d0 * fmin;
    const int nper = (int)(per + 0.5f);
    B->halves = nper >= 2 && (nper % 2) == 0 && fabsf(per - (float)nper) < 0.05f;
    if (with_guard && B->halves) {
        *guard = B->nb;
        B->nh[*guard] = usable_harmonics(0.5f * fmin, d);
        B->off[*guard] = B->np;
        B->omega[*guard] = TWO_PI * 0.5f * fmin;
        B->np += 2 * B->nh[*guard];
        B->nb++;
    }
    return 1;
}

/* Per beacon its estimate from the fitted channels, and the guard power; the
 * covariance from each channel's factor (finish) or the cached fit's blocks
 * (finish_cached: its own function, so the loop's stack never carries the
 * general path's inverse columns). */
/* Centre of the pair's used samples [ns from the frame start] (one 64-bit
 * division per pair, shared by its beacons). */
static float centre_ns(const chan_fit_t cf[2], const hf_pair_t *p)
{
    const uint16_t nu = (uint16_t)(cf[0].used + cf[1].used);
    return nu ? (float)(p->t_ref + (cf[0].tsum + cf[1].tsum) / (int64_t)nu) : 0.0f;
}

static void estimate_one(const chan_fit_t cf[2], const basis_t *B, float t_centre, int k,
                         const float C[][2 * HF_NH_MAX], orvs_pair_est_t *o)
{
    (void)beacon_estimate(cf, B, k, C, o);
    o->n[0] = cf[0].used;
    o->n[1] = cf[1].used;
    o->t_centre_ns = t_centre;
}

static float finish(const chan_fit_t cf[2], const basis_t *B, const hf_pair_t *p, int n_beacons,
                    const int map[], int guard, orvs_pair_est_t out[])
{
    if (!cf[0].ok || !cf[1].ok)
        return 0.0f;
    float C[2 * HF_NH_MAX][2 * HF_NH_MAX];
    for (int k = 0; k < n_beacons; k++) {
        if (map[k] < 0)
            continue;
        cov_block(cf, B->np, B->off[map[k]], 2 * B->nh[map[k]], C);
        estimate_one(cf, B, centre_ns(cf, p), map[k], (const float (*)[2 * HF_NH_MAX])C, &out[k]);
    }
    if (guard < 0)
        return 0.0f;
    cov_block(cf, B->np, B->off[guard], 2 * B->nh[guard], C);
    return guard_power(cf, B, guard, (const float (*)[2 * HF_NH_MAX])C);
}

static float finish_cached(const chan_fit_t cf[2], const basis_t *B, const hf_pair_t *p,
                           int n_beacons, const int map[], int guard, const orvs_mb_fit_t *g,
                           orvs_pair_est_t out[])
{
    if (!cf[0].ok || !cf[1].ok)
        return 0.0f;
    const float tc = centre_ns(cf, p);
    for (int k = 0; k < n_beacons; k++) {
        if (map[k] < 0)
            continue;
        const int j = map[k];
        estimate_one(cf, B, tc, j, (const float (*)[2 * HF_NH_MAX])g->W[j], &out[k]);
    }
    if (guard < 0)
        return 0.0f;
    return guard_power(cf, B, guard, (const float (*)[2 * HF_NH_MAX])g->W[guard]);
}

float orvs_demod_lockin_multi(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, int n_beacons,
                              const float freqs_hz[], uint16_t sat_low, uint16_t sat_high,
                              orvs_pair_est_t out[])
{
    if (n_beacons < 1)
        return 0.0f;
    if (n_beacons > ORVS_MB_MAX)
        n_beacons = ORVS_MB_MAX;
    hf_pair_t p;
    basis_t B;
    int map[ORVS_MB_MAX], guard;
    hf_pair_scan(f, ch_a, ch_b, sat_low, sat_high, &p);
    if (!setup(n_beacons, freqs_hz, out, &p, &B, map, &guard, 1))
        return 0.0f;
    chan_fit_t cf[2];
    float L[2][MB_TRI];
    const hf_chan_t *qa = &p.c[0], *qb = &p.c[1];
    if (qa->uniform && qb->uniform && qa->strided && qb->strided && qa->step_ns == qb->step_ns &&
        qa->m == qb->m && qa->step_ns > 0u) {
        fit_pair_shared(f, &p, &B, cf, L[0]);
    } else {
        for (int c = 0; c < 2; c++)
            fit_chan(f, &p.c[c], p.t_ref, &B, &cf[c], L[c]);
    }
    return finish(cf, &B, &p, n_beacons, map, guard, out);
}

float orvs_demod_lockin_multi_fit(const orvs_frame_t *f, const fs_frame_t *fs, uint8_t ch_a,
                                  uint8_t ch_b, int n_beacons, const float freqs_hz[],
                                  uint16_t sat_low, uint16_t sat_high, orvs_mb_fit_t *fit,
                                  orvs_pair_est_t out[])
{
    if (n_beacons < 1)
        return 0.0f;
    if (n_beacons > ORVS_MB_MAX)
        n_beacons = ORVS_MB_MAX;
    hf_pair_t p;
    basis_t B;
    int map[ORVS_MB_MAX], guard;
    if (fs == NULL) {
        for (int k = 0; k < n_beacons; k++)
            memset(&out[k], 0, sizeof out[k]);
        return -1.0f;
    }
    hf_pair_from_scan(fs, ch_a, ch_b, sat_low, sat_high, &p);
    if (!setup(n_beacons, freqs_hz, out, &p, &B, map, &guard, 0))
        return 0.0f;
    const hf_chan_t *qa = &p.c[0], *qb = &p.c[1];
    const uint16_t nvf = hf_n_valid(f);
    if (!(qa->uniform && qb->uniform && qa->strided && qb->strided && qa->step_ns == qb->step_ns &&
          qa->m == qb->m && qa->step_ns > 0u && qa->m <= ORVS_MB_WIN_MAX &&
          (uint32_t)qa->first_idx + (uint32_t)(qa->n - 1u) * qa->idx_stride < nvf &&
          (uint32_t)qb->first_idx + (uint32_t)(qb->n - 1u) * qb->idx_stride < nvf))
        return -1.0f;
    if (!fit_matches(&B, qa->m, qa->step_ns, fit))
        fit_build(&B, qa->m, qa->step_ns, fit);
    if (!fit->ok)
        return 0.0f;
    chan_fit_t cf[2];
    float sw = fit_pair_cached(f, &p, &B, fit, cf);
    (void)finish_cached(cf, &B, &p, n_beacons, map, guard, fit, out);
    return (cf[0].ok && cf[1].ok) ? sw : 0.0f;
}
