/* orvs_host: the ORVS firmware (core + app) as a Linux program.
 *
 *   orvs_host [--windows FILE|-] [--out FILE|-] [--pty] [--pty-link PATH]
 *             [--mavlink-in FILE|FIFO] [--table-file FILE] [--param NAME=VALUE]...
 *             [--sysid N] [--compid N] [--quiet]
 *
 * Reads sample windows (.orvw, window_reader.h) from a file, pipe or stdin, runs
 * each frame through orvs_app (the same code as the MCU) and writes the MAVLink
 * stream to stdout, a file, or a pseudo-terminal it creates (its path printed on
 * stdout as "PTY <path>"). MAVLink input (parameters, table upload) is read from
 * the pty, or from --mavlink-in (a regular file is read whole before the first
 * window; a fifo is polled alongside the windows). The calibration table's flash
 * sector is the --table-file (read at start, replaced atomically on upload).
 * Time is the frames' time: HEARTBEAT/ORVS_STATUS come once per second of frame
 * time, and a last ORVS_STATUS is sent at the end of the input.
 * Exit: 0 at the end of input or on SIGTERM/SIGINT, 2 for a refused stream header
 * or bad arguments, 1 for I/O errors.
 */
#define _DEFAULT_SOURCE 1
#define _XOPEN_SOURCE 700

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include "orvs_app/app.h"
#include "window_reader.h"

#define MAX_ERR_LINES 20u
#define PTY_WAIT_MS 200

typedef struct {
    int out_fd;
    int out_is_pty;
    int out_dropping;        /* pty reader absent: drop instead of waiting */
    int out_failed;
    uint64_t dropped;
    const char *table_file;
    const char *windows_name;
    int quiet;
    unsigned err_lines;
    int plan_applied;
    const orvs_wr_t *reader;
    orvs_app_t *app;
} host_t;

static volatile sig_atomic_t g_stop;

static void on_signal(int sig)
{
    (void)sig;
    g_stop = 1;
}

/* ---- output -------------------------------------------------------------- */

static void host_write(void *ctx, const uint8_t *buf, uint16_t len)
{
    host_t *h = ctx;
    size_t done = 0;
    if (h->out_failed) {
        return;
    }
    while (done < len) {
        ssize_t w = write(h->out_fd, buf + done, len - done);
        if (w > 0) {
            done += (size_t)w;
            h->out_dropping = 0;
            continue;
        }
        if (w < 0 && errno == EINTR) {
            continue;
        }
        if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK) && !h->out_dropping) {
            struct pollfd p = {.fd = h->out_fd, .events = POLLOUT};
            if (poll(&p, 1, PTY_WAIT_MS) > 0) {
                continue;
            }
        }
        if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
            /* nobody reads the pty: drop whole packets (a partial one would desync) */
            if (!h->out_dropping && !h->quiet) {
                fprintf(stderr, "orvs_host: pty output not read; dropping messages\n");
            }
            h->out_dropping = 1;
            h->dropped++;
            return;
        }
        if (!h->quiet) {
            fprintf(stderr, "orvs_host: output: %s\n", w < 0 ? strerror(errno) : "closed");
        }
        h->out_failed = 1;
        g_stop = 1;
        return;
    }
}

/* ---- table file (the flash sector) --------------------------------------- */

static int host_table_store(void *ctx, const uint8_t *buf, uint32_t len)
{
    host_t *h = ctx;
    if (h->table_file == NULL) {
        return -1;
    }
    char tmp[4096];
    if (snprintf(tmp, sizeof tmp, "%s.tmp%ld", h->table_file, (long)getpid()) >= (int)sizeof tmp) {
        return -1;
    }
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) {
        return -1;
    }
    size_t done = 0;
    while (done < len) {
        ssize_t w = write(fd, buf + done, len - done);
        if (w < 0 && errno == EINTR) {
            continue;
        }
        if (w <= 0) {
            close(fd);
            unlink(tmp);
            return -1;
        }
        done += (size_t)w;
    }
    if (fsync(fd) != 0 || close(fd) != 0 || rename(tmp, h->table_file) != 0) {
        unlink(tmp);
        return -1;
    }
    return 0;
}

/* Reads up to cap bytes; returns the length, 0 if absent, -1 on error. */
static long read_file_bytes(const char *path, uint8_t *buf, size_t cap)
{
    int fd = open(path, O_RDONLY);
    if (fd < 0) {
        return errno == ENOENT ? 0 : -1;
    }
    size_t have = 0;
    while (have < cap) {
        ssize_t r = read(fd, buf + have, cap - have);
        if (r < 0 && errno == EINTR) {
            continue;
        }
        if (r < 0) {
            close(fd);
            return -1;
        }
        if (r == 0) {
            break;
        }
        have += (size_t)r;
    }
    close(fd);
    return (long)have;
}

/* ---- window reader sink -------------------------------------------------- */

static void apply_header_plan(host_t *h)
{
    h->plan_applied = 1;
    /* the frames were acquired with the header's plan: process them with it */
    uint8_t plan = h->reader->plan;
    if (plan != ORVS_WIN_PLAN_UNSET && orvs_app_param_set(h->app, "ORVS_PLAN", (float)plan) != 0) {
        /* unknown, or refused by the configuration (a beacon table runs only on
         * the simultaneous plan, ORVS_BCN_N) */
        fprintf(stderr, "orvs_host: %s: byte 8: plan %u %s; using %u\n", h->windows_name, plan,
                plan < ORVS_PLAN_COUNT ? "refused (a beacon table needs plan 1, simultaneous)"
                                       : "unknown",
                h->app->cfg.plan);
    }
}

static void on_frame(void *ctx, const orvs_frame_t *f)
{
    host_t *h = ctx;
    if (!h->plan_applied) {
        apply_header_plan(h);
    }
    orvs_app_on_frame(h->app, f);
    uint64_t end_us = f->t0_us;
    if (f->n > 0u) {
        end_us += f->s[f->n - 1u].t_ns / 1000u;
    }
    orvs_app_tick(h->app, end_us);
}

static void on_error(void *ctx, orvs_wr_error_t code, uint64_t offset, const char *what)
{
    host_t *h = ctx;
    (void)code;
    orvs_app_count_bad_frame(h->app); /* a refused header counts as one bad window */
    if (h->err_lines < MAX_ERR_LINES) {
        fprintf(stderr, "orvs_host: %s: byte %llu: %s\n", h->windows_name,
                (unsigned long long)offset, what);
    } else if (h->err_lines == MAX_ERR_LINES) {
        fprintf(stderr, "orvs_host: %s: further input errors counted, not printed\n",
                h->windows_name);
    }
    h->err_lines++;
}

/* ---- setup --------------------------------------------------------------- */

static int open_pty(const char *link, int *slave_keep)
{
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0) {
        return -1;
    }
    const char *name = ptsname(m);
    if (name == NULL) {
        return -1;
    }
    /* Keep the slave open ourselves: the master then never sees a hangup between
     * clients, and raw mode (no echo, no line discipline) is set once here. */
    int s = open(name, O_RDWR | O_NOCTTY);
    if (s < 0) {
        return -1;
    }
    struct termios t;
    if (tcgetattr(s, &t) == 0) {
        cfmakeraw(&t);
        tcsetattr(s, TCSANOW, &t);
    }
    *slave_keep = s;
    fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
    if (link != NULL) {
        unlink(link);
        if (symlink(name, link) != 0) {
            fprintf(stderr, "orvs_host: cannot create %s: %s\n", link, strerror(errno));
        }
    }
    printf("PTY %s\n", name);
    fflush(stdout);
    return m;
}

static void usage(void)
{
    fprintf(stderr,
            "usage: orvs_host [--windows FILE|-] [--out FILE|-] [--pty] [--pty-link PATH]\n"
            "                 [--mavlink-in FILE|FIFO] [--table-file FILE]\n"
            "                 [--param NAME=VALUE]... [--sysid N] [--compid N] [--quiet]\n");
}

static int parse_u8(const char *s, uint8_t *out)
{
    char *end = NULL;
    long v = strtol(s, &end, 10);
    if (end == s || *end != '\0' || v < 1 || v > 255) {
        return -1;
    }
    *out = (uint8_t)v;
    return 0;
}

int main(int argc, char **argv)
{
    /* Large (two table buffers): static storage, never the stack. */
    static orvs_app_t app;
    static uint8_t stored[ORVS_APP_TABLE_CAP + 1u];
    static orvs_wr_t reader;
    static uint8_t iobuf[65536];

    const char *windows = "-", *out = "-", *mav_in = NULL, *pty_link = NULL;
    const char *params[32];
    unsigned nparams = 0;
    int use_pty = 0;
    uint8_t sysid = 1, compid = 0;
    host_t h;
    memset(&h, 0, sizeof h);
    h.app = &app;

    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = (i + 1 < argc) ? argv[i + 1] : NULL;
        if (strcmp(a, "--pty") == 0) {
            use_pty = 1;
        } else if (strcmp(a, "--quiet") == 0) {
            h.quiet = 1;
        } else if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage();
            return 0;
        } else if (v == NULL) {
            usage();
            return 2;
        } else if (strcmp(a, "--windows") == 0) {
            windows = v, i++;
        } else if (strcmp(a, "--out") == 0) {
            out = v, i++;
        } else if (strcmp(a, "--mavlink-in") == 0) {
            mav_in = v, i++;
        } else if (strcmp(a, "--pty-link") == 0) {
            pty_link = v, use_pty = 1, i++;
        } else if (strcmp(a, "--table-file") == 0) {
            h.table_file = v, i++;
        } else if (strcmp(a, "--param") == 0 && nparams < 32u) {
            params[nparams++] = v, i++;
        } else if (strcmp(a, "--sysid") == 0 && parse_u8(v, &sysid) == 0) {
            i++;
        } else if (strcmp(a, "--compid") == 0 && parse_u8(v, &compid) == 0) {
            i++;
        } else {
            fprintf(stderr, "orvs_host: bad argument %s %s\n", a, v);
            usage();
            return 2;
        }
    }

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal; /* no SA_RESTART: poll returns EINTR and the loop ends */
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    int pty_slave = -1, mav_fd = -1, win_fd;
    if (use_pty) {
        h.out_fd = open_pty(pty_link, &pty_slave);
        if (h.out_fd < 0) {
            fprintf(stderr, "orvs_host: cannot create a pty: %s\n", strerror(errno));
            return 1;
        }
        h.out_is_pty = 1;
        mav_fd = h.out_fd;
    } else if (strcmp(out, "-") == 0) {
        h.out_fd = STDOUT_FILENO;
    } else {
        h.out_fd = open(out, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (h.out_fd < 0) {
            fprintf(stderr, "orvs_host: %s: %s\n", out, strerror(errno));
            return 1;
        }
    }
    h.windows_name = strcmp(windows, "-") == 0 ? "<stdin>" : windows;
    win_fd = strcmp(windows, "-") == 0 ? STDIN_FILENO : open(windows, O_RDONLY);
    if (win_fd < 0) {
        fprintf(stderr, "orvs_host: %s: %s\n", windows, strerror(errno));
        return 1;
    }

    long stored_len = 0;
    if (h.table_file != NULL) {
        stored_len = read_file_bytes(h.table_file, stored, sizeof stored);
        if (stored_len < 0) {
            fprintf(stderr, "orvs_host: %s: %s\n", h.table_file, strerror(errno));
            return 1;
        }
    }
    orvs_app_io_t io = {.write = host_write, .table_store = host_table_store, .ctx = &h};
    orvs_app_init(&app, &io, stored_len > 0 ? stored : NULL, (uint32_t)stored_len);
    app.sysid = sysid;
    if (compid != 0u) {
        app.compid = compid;
    }
    if (h.table_file != NULL && app.table_state == ORVS_TABLE_REFUSED) {
        fprintf(stderr, "orvs_host: %s: stored table refused; running uncalibrated\n",
                h.table_file);
    }
    for (unsigned k = 0; k < nparams; k++) {
        char name[64];
        const char *eq = strchr(params[k], '=');
        char *end = NULL;
        float val = eq ? strtof(eq + 1, &end) : 0.0f;
        size_t nl = eq ? (size_t)(eq - params[k]) : 0u;
        if (eq == NULL || nl == 0u || nl >= sizeof name || end == eq + 1 || *end != '\0') {
            fprintf(stderr, "orvs_host: --param %s: expected NAME=VALUE\n", params[k]);
            return 2;
        }
        memcpy(name, params[k], nl);
        name[nl] = '\0';
        int rc = orvs_app_param_set(&app, name, val);
        if (rc != 0) {
            fprintf(stderr, "orvs_host: --param %s: %s\n", params[k],
                    rc == -1 ? "unknown parameter" : "value out of range");
            return 2;
        }
    }

    if (mav_in != NULL) {
        mav_fd = open(mav_in, O_RDONLY | O_NONBLOCK);
        if (mav_fd < 0) {
            fprintf(stderr, "orvs_host: %s: %s\n", mav_in, strerror(errno));
            return 1;
        }
        struct stat st;
        if (fstat(mav_fd, &st) == 0 && S_ISREG(st.st_mode)) {
            /* a recorded input: all of it applies before the first window */
            ssize_t r;
            while ((r = read(mav_fd, iobuf, sizeof iobuf)) > 0) {
                for (ssize_t off = 0; off < r; off += 65535) {
                    size_t n = (size_t)(r - off) > 65535u ? 65535u : (size_t)(r - off);
                    orvs_app_on_rx(&app, iobuf + off, (uint16_t)n);
                }
            }
            close(mav_fd);
            mav_fd = use_pty ? h.out_fd : -1; /* then the pty is the live input */
        } else if (use_pty) {
            fprintf(stderr, "orvs_host: --mavlink-in %s: a live input besides the pty; "
                            "use one (a regular file is fine)\n", mav_in);
            return 2;
        }
    }

    orvs_wr_init(&reader);
    orvs_wr_sink_t sink = {.on_frame = on_frame, .on_error = on_error, .ctx = &h};
    int rc = 0;
    h.reader = &reader;
    while (!g_stop) {
        struct pollfd p[2] = {{.fd = win_fd, .events = POLLIN}, {.fd = mav_fd, .events = POLLIN}};
        int np = poll(p, 2, 100);
        if (np < 0) {
            if (errno == EINTR) {
                continue;
            }
            fprintf(stderr, "orvs_host: poll: %s\n", strerror(errno));
            rc = 1;
            break;
        }
        if (mav_fd >= 0 && (p[1].revents & (POLLIN | POLLHUP | POLLERR))) {
            ssize_t r = read(mav_fd, iobuf, sizeof iobuf < 65535u ? sizeof iobuf : 65535u);
            if (r > 0) {
                orvs_app_on_rx(&app, iobuf, (uint16_t)r);
            } else if (r == 0 || (errno != EAGAIN && errno != EINTR && errno != EIO)) {
                if (mav_fd != h.out_fd) {
                    close(mav_fd); /* the fifo's writer is gone: no more input */
                }
                mav_fd = -1;
            }
        }
        if (p[0].revents & (POLLIN | POLLHUP | POLLERR)) {
            ssize_t r = read(win_fd, iobuf, sizeof iobuf);
            if (r < 0 && (errno == EINTR || errno == EAGAIN)) {
                continue;
            }
            if (r < 0) {
                fprintf(stderr, "orvs_host: %s: %s\n", h.windows_name, strerror(errno));
                rc = 1;
                break;
            }
            if (r == 0) {
                orvs_wr_finish(&reader, &sink);
                break;
            }
            if (orvs_wr_feed(&reader, iobuf, (size_t)r, &sink) != 0) {
                rc = 2; /* header refused: nothing in this stream can be trusted */
                break;
            }
        }
    }
    orvs_app_send_status(&app, app.last_now_us);
    if (!h.quiet) {
        fprintf(stderr,
                "orvs_host: %u frames, %u measurements, %u bad frames, %u bad MAVLink, "
                "%llu dropped\n",
                app.n.frames, app.n.measurements, app.n.bad_frames + app.core.bad_frames,
                app.n.bad_mavlink, (unsigned long long)h.dropped);
    }
    if (pty_link != NULL) {
        unlink(pty_link);
    }
    if (pty_slave >= 0) {
        close(pty_slave);
    }
    return rc;
}
