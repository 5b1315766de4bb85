/* The native `winded` command: winded.launcher's client side of the resident server's protocol
 * (docs/server.md), in C.
 *
 * Why: the Python launcher pays an interpreter start (0.058 s of CPU on the project's machine,
 * most of it site-packages' .pth files) before it can hand a call to the server; this program
 * does the same in about a millisecond.  Whenever the server does not take the call (no socket,
 * a stale one, a directory not private to this user, a peer of another user, a refusal: another
 * version, checkout, interpreter or interpreter environment, changed sources) or the call is not
 * for a server (WINDED_SERVER=off, `winded server ...`) it execs the Python entry instead, so a
 * command behaves as it does with the Python launcher, WINDED_SERVER=auto included.
 *
 * What is sent, as winded.launcher.forward sends it: a length-prefixed message "run {...}" whose
 * payload is a Python literal of a dict (the server reads it with ast.literal_eval): the key
 * (winded's version, checkout, interpreter; written at build time), argv[0] (the path the
 * kernel ran, AT_EXECFN, as a console script's sys.argv[0]), the arguments, the environment
 * as the interpreter would have it (os.environ: UTF-8 with surrogateescape, the first of
 * duplicate names, PEP 538's LC_CTYPE coercion) and the umask; stdin, stdout, stderr and the
 * working directory go along as descriptors (SCM_RIGHTS).  The answers: "pid N", then
 * "exit CODE SIGNAL CPU_S"; or "refused REASON".
 *
 * The constants (the key, the socket's name, the interpreter, the limits, the forwarded
 * signals) come from winded.launcher through winded_launcher_config.h, which
 * winded.native_launcher writes at build time: one source of truth.  Written by hand: no
 * library speaks this protocol, and it needs only POSIX and Linux's SO_PEERCRED.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <langinfo.h>
#include <limits.h>
#include <locale.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/auxv.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/types.h>
#include <sys/un.h>
#include <unistd.h>

#include "winded_launcher_config.h"

extern char **environ;

/* ---- a growable text buffer -------------------------------------------------------------- */

typedef struct {
    char *p;
    size_t n, cap;
    int failed; /* out of memory: the request is not sent (the Python entry runs) */
} Buf;

static void put(Buf *b, const char *s, size_t n) {
    if (b->failed) return;
    if (b->n + n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 8192;
        while (cap < b->n + n + 1) cap *= 2;
        char *p = realloc(b->p, cap);
        if (!p) {
            b->failed = 1;
            return;
        }
        b->p = p;
        b->cap = cap;
    }
    memcpy(b->p + b->n, s, n);
    b->n += n;
    b->p[b->n] = '\0';
}

static void put_str(Buf *b, const char *s) { put(b, s, strlen(s)); }

/* ---- bytes as Python str literals ---------------------------------------------------------- */

/* Length of the UTF-8 sequence at s that Python's strict decoder accepts (no overlong forms, no
 * surrogates, nothing above U+10FFFF), 0 when there is none. */
static size_t utf8_len(const unsigned char *s, size_t n) {
    unsigned c = s[0], lo = 0x80, hi = 0xBF;
    size_t len;
    if (c < 0x80) return 1;
    if (c >= 0xC2 && c <= 0xDF) {
        len = 2;
    } else if (c >= 0xE0 && c <= 0xEF) {
        len = 3;
        if (c == 0xE0) lo = 0xA0;
        if (c == 0xED) hi = 0x9F;
    } else if (c >= 0xF0 && c <= 0xF4) {
        len = 4;
        if (c == 0xF0) lo = 0x90;
        if (c == 0xF4) hi = 0x8F;
    } else {
        return 0;
    }
    if (n < len || s[1] < lo || s[1] > hi) return 0;
    for (size_t i = 2; i < len; i++)
        if (s[i] < 0x80 || s[i] > 0xBF) return 0;
    return len;
}

/* A Python str literal of the str that os.fsdecode makes of these bytes with a UTF-8 file system
 * encoding (surrogateescape: each byte of an invalid sequence becomes U+DC80 + byte; decoding
 * goes on at the next byte, which is what Python's error handler does too, since a continuation
 * byte never starts a valid sequence). */
static void put_literal(Buf *b, const char *str, size_t n) {
    const unsigned char *s = (const unsigned char *)str;
    char esc[8];
    size_t i = 0, run = 0; /* run: plain bytes not yet copied, ending at i */
    put(b, "'", 1);
    while (i < n) {
        unsigned c = s[i];
        size_t k = 0;
        if (c >= 0x20 && c < 0x7F && c != '\\' && c != '\'') {
            k = 1;
        } else if (c >= 0x80) {
            k = utf8_len(s + i, n - i);
        }
        if (k) {
            i += k;
            run += k;
            continue;
        }
        put(b, str + i - run, run);
        run = 0;
        if (c == '\\' || c == '\'') {
            esc[0] = '\\';
            esc[1] = (char)c;
            put(b, esc, 2);
        } else if (c < 0x80) {
            snprintf(esc, sizeof esc, "\\x%02x", c);
            put(b, esc, 4);
        } else {
            snprintf(esc, sizeof esc, "\\udc%02x", c);
            put(b, esc, 6);
        }
        i++;
    }
    put(b, str + i - run, run);
    put(b, "'", 1);
}

static int has_non_ascii(const char *s) {
    for (; *s; s++)
        if ((unsigned char)*s >= 0x80) return 1;
    return 0;
}

/* ---- what the interpreter would see -------------------------------------------------------- */

/* PEP 538, as Python does at start (Python/pylifecycle.c, _Py_CoerceLegacyLocale): with LC_ALL
 * unset or empty and the LC_CTYPE locale "C", it sets LC_CTYPE to the first of C.UTF-8, C.utf8,
 * UTF-8 the C library has (with a codeset) in its own environment, so in os.environ.
 * *coerce: that value or NULL.  *utf8: the file system encoding is UTF-8 (PEP 540's UTF-8 mode
 * in the C or POSIX locale or with PYTHONUTF8=1, or a UTF-8 locale).  Returns 0 when the
 * interpreter's own rules are needed (PYTHONCOERCECLOCALE or an unusual PYTHONUTF8): the Python
 * entry then does everything. */
static int interpreter_locale(const char **coerce, int *utf8) {
    static const char *const targets[] = {"C.UTF-8", "C.utf8", "UTF-8"};
    const char *v = getenv("PYTHONCOERCECLOCALE");
    const char *u = getenv("PYTHONUTF8");
    const char *all = getenv("LC_ALL");
    const char *loc;
    int c_locale, utf8_mode;
    *coerce = NULL;
    if (v && *v) return 0;
    if (u && *u && strcmp(u, "0") != 0 && strcmp(u, "1") != 0) return 0;
    loc = setlocale(LC_CTYPE, "");
    if (!loc) loc = setlocale(LC_CTYPE, NULL);
    c_locale = loc && strcmp(loc, "C") == 0;
    utf8_mode = (u && strcmp(u, "1") == 0) ||
                (!(u && *u) && loc && (strcmp(loc, "C") == 0 || strcmp(loc, "POSIX") == 0));
    if (c_locale && !(all && *all)) {
        for (size_t i = 0; i < sizeof targets / sizeof *targets; i++) {
            if (setlocale(LC_CTYPE, targets[i])) {
                const char *codeset = nl_langinfo(CODESET);
                if (codeset && *codeset) {
                    *coerce = targets[i];
                    break;
                }
                setlocale(LC_CTYPE, "");
            }
        }
    }
    {
        const char *codeset = nl_langinfo(CODESET);
        *utf8 = utf8_mode || (codeset && strcmp(codeset, "UTF-8") == 0);
    }
    return 1;
}

/* The request's payload; 0 when the Python entry must decide (see interpreter_locale; or bytes
 * that are not ASCII when the file system encoding is not UTF-8) or memory ran out. */
static int build_request(Buf *b, int argc, char **argv, const char *argv0) {
    const char *coerce;
    int utf8, coerced = 0;
    char num[32];
    if (!interpreter_locale(&coerce, &utf8)) return 0;
    if (!utf8) {
        if (has_non_ascii(argv0)) return 0;
        for (int i = 1; i < argc; i++)
            if (has_non_ascii(argv[i])) return 0;
        for (char **e = environ; *e; e++)
            if (has_non_ascii(*e)) return 0;
    }
    put_str(b, "run {'key': " WL_KEY_LITERAL ", 'argv0': ");
    put_literal(b, argv0, strlen(argv0));
    put_str(b, ", 'args': [");
    for (int i = 1; i < argc; i++) {
        if (i > 1) put_str(b, ", ");
        put_literal(b, argv[i], strlen(argv[i]));
    }
    put_str(b, "], 'main_package': None, 'env': {");
    /* os.environ: entries without '=' skipped, the first of duplicate names kept
     * (Modules/posixmodule.c, convertenviron) */
    int first = 1;
    for (char **e = environ; *e; e++) {
        const char *eq = strchr(*e, '=');
        if (!eq) continue;
        size_t klen = (size_t)(eq - *e);
        int dup = 0;
        for (char **f = environ; f < e && !dup; f++)
            dup = strncmp(*f, *e, klen + 1) == 0;
        if (dup) continue;
        const char *value = eq + 1;
        if (coerce && klen == 8 && memcmp(*e, "LC_CTYPE", 8) == 0) {
            value = coerce; /* setenv replaces the first LC_CTYPE */
            coerced = 1;
        }
        if (!first) put_str(b, ", ");
        first = 0;
        put_literal(b, *e, klen);
        put_str(b, ": ");
        put_literal(b, value, strlen(value));
    }
    if (coerce && !coerced) {
        if (!first) put_str(b, ", ");
        put_str(b, "'LC_CTYPE': ");
        put_literal(b, coerce, strlen(coerce));
    }
    mode_t mask = umask(022);
    umask(mask);
    snprintf(num, sizeof num, "}, 'umask': %u}", (unsigned)mask);
    put_str(b, num);
    return !b->failed;
}

/* ---- the socket ---------------------------------------------------------------------------- */

/* The server's socket path (winded.launcher.runtime_dir and socket_path): 0 when the directory
 * is missing or not private to this user, or the path is too long. */
static int socket_path(char *out, size_t cap) {
    const char *base = getenv("XDG_RUNTIME_DIR");
    char dir[4096];
    struct stat st;
    int n;
    if (base && base[0] == '/') { /* os.path.join(base, RUNTIME_SUBDIR) */
        size_t len = strlen(base);
        n = snprintf(dir, sizeof dir, "%s%s%s", base, base[len - 1] == '/' ? "" : "/", WL_RUNTIME_SUBDIR);
    } else {
        n = snprintf(dir, sizeof dir, "%s%u", WL_TMP_RUNTIME_PREFIX, (unsigned)getuid());
    }
    if (n < 0 || (size_t)n >= sizeof dir) return 0;
    if (lstat(dir, &st) != 0 || !S_ISDIR(st.st_mode) || st.st_uid != getuid() || (st.st_mode & 077)) return 0;
    n = snprintf(out, cap, "%s/%s", dir, WL_SOCKET_NAME);
    return n > 0 && (size_t)n < cap && (size_t)n < WL_SUN_PATH_MAX;
}

static int read_full(int s, char *p, size_t n) {
    while (n) {
        ssize_t r = recv(s, p, n, 0);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) return -1;
        p += r;
        n -= (size_t)r;
    }
    return 0;
}

/* One message (exactly its bytes: the next one may follow), NUL-terminated; NULL at EOF, on an
 * error or a message longer than the protocol's limit. */
static char *recv_message(int s) {
    unsigned char h[4];
    if (read_full(s, (char *)h, 4) != 0) return NULL;
    uint32_t n = (uint32_t)h[0] << 24 | (uint32_t)h[1] << 16 | (uint32_t)h[2] << 8 | h[3];
    if (n > WL_MAX_MESSAGE_BYTES) return NULL;
    char *m = malloc((size_t)n + 1);
    if (!m) return NULL;
    if (read_full(s, m, n) != 0) {
        free(m);
        return NULL;
    }
    m[n] = '\0';
    return m;
}

/* The message with stdin, stdout, stderr and the working directory attached to its first bytes. */
static int send_request(int s, const Buf *b, int cwd) {
    size_t len = b->n;
    unsigned char h[4] = {(unsigned char)(len >> 24), (unsigned char)(len >> 16), (unsigned char)(len >> 8),
                          (unsigned char)len};
    int fds[4] = {0, 1, 2, cwd};
    union {
        char buf[CMSG_SPACE(sizeof fds)];
        struct cmsghdr align;
    } control;
    struct iovec iov[2] = {{h, 4}, {b->p, len}};
    struct msghdr msg = {0};
    memset(&control, 0, sizeof control);
    msg.msg_iov = iov;
    msg.msg_iovlen = 2;
    msg.msg_control = control.buf;
    msg.msg_controllen = sizeof control.buf;
    struct cmsghdr *c = CMSG_FIRSTHDR(&msg);
    c->cmsg_level = SOL_SOCKET;
    c->cmsg_type = SCM_RIGHTS;
    c->cmsg_len = CMSG_LEN(sizeof fds);
    memcpy(CMSG_DATA(c), fds, sizeof fds);
    ssize_t sent;
    do {
        sent = sendmsg(s, &msg, MSG_NOSIGNAL);
    } while (sent < 0 && errno == EINTR);
    if (sent < 0) return -1; /* EBADF: a closed stdin/stdout/stderr (the Python entry runs) */
    size_t done = (size_t)sent, total = 4 + len;
    while (done < total) {
        const char *p = done < 4 ? (const char *)h + done : b->p + (done - 4);
        size_t n = done < 4 ? 4 - done : total - done;
        ssize_t r = send(s, p, n, MSG_NOSIGNAL);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) return -1;
        done += (size_t)r;
    }
    return 0;
}

/* ---- the child's signals ------------------------------------------------------------------- */

static volatile sig_atomic_t child;

static void pass_on(int signum) {
    int saved = errno;
    kill((pid_t)child, signum);
    errno = saved;
}

static void stop_both(int signum) { /* Ctrl+Z: the child stops, then this process, as one job */
    int saved = errno;
    (void)signum;
    kill((pid_t)child, SIGSTOP);
    kill(getpid(), SIGSTOP);
    kill((pid_t)child, SIGCONT);
    errno = saved;
}

static void handle(int signum, void (*fn)(int)) {
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = fn;
    sa.sa_flags = SA_RESTART;
    sigemptyset(&sa.sa_mask);
    sigaction(signum, &sa, NULL);
}

/* ---- the call ------------------------------------------------------------------------------ */

static void run_python(int server_tried, int argc, char **argv, const char *argv0) {
    char **av = calloc((size_t)argc + 5, sizeof *av);
    if (av) {
        av[0] = (char *)WL_PYTHON;
        av[1] = (char *)"-c";
        av[2] = (char *)WL_FALLBACK_CODE;
        av[3] = (char *)(server_tried ? "1" : "0");
        av[4] = (char *)argv0;
        for (int i = 1; i < argc; i++) av[4 + i] = argv[i];
        execv(WL_PYTHON, av);
    }
    fprintf(stderr, "winded: error: cannot run %s: %s (the interpreter this launcher was built for; run install.sh again)\n",
            WL_PYTHON, strerror(errno));
    exit(127);
}

/* 1 when the call is for the server (winded.launcher.main's test), 0 when the Python entry
 * decides (WINDED_SERVER off, `winded server ...`, a value that is not ASCII). */
static int server_wanted(int argc, char **argv) {
    static const char *const off[] = WL_OFF_MODES;
    static const char space[] = " \t\n\r\v\f\x1c\x1d\x1e\x1f"; /* str.strip()'s, in ASCII */
    const char *m = getenv("WINDED_SERVER");
    char v[16];
    size_t a, z;
    if (argc > 1 && strcmp(argv[1], "server") == 0) return 0;
    if (!m) return 1;
    if (has_non_ascii(m)) return 0;
    for (a = 0; m[a] && strchr(space, m[a]); a++) {
    }
    for (z = strlen(m); z > a && strchr(space, m[z - 1]); z--) {
    }
    if (z - a >= sizeof v) return 1; /* longer than any off mode */
    for (size_t i = a; i < z; i++) v[i - a] = (char)(m[i] >= 'A' && m[i] <= 'Z' ? m[i] - 'A' + 'a' : m[i]);
    v[z - a] = '\0';
    for (size_t i = 0; i < sizeof off / sizeof *off; i++)
        if (strcmp(v, off[i]) == 0) return 0;
    return 1;
}

enum { NOT_REACHED, REFUSED, RAN };

/* Hand the call to the server.  NOT_REACHED: no socket of this launcher's key (none runs, or the
 * launcher was built for another version or checkout, so the Python entry must look for a
 * server itself); REFUSED: a server of this key answered and refused (nothing ran); RAN: the
 * child ran, *code is its exit code and *signum the signal it died of (0: none), or the server
 * failed after the child started (*code 1, the error printed).  req stays the caller's. */
static int forward(const Buf *req, int *code, int *signum) {
    char path[WL_SUN_PATH_MAX + 64];
    struct sockaddr_un addr;
    struct ucred cred;
    socklen_t cred_len = sizeof cred;
    struct timeval timeout = {WL_TIMEOUT_S, 0}, none = {0, 0};
    char *answer;
    int s, cwd;
    if (!socket_path(path, sizeof path)) return NOT_REACHED;
    s = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (s < 0) return NOT_REACHED;
    memset(&addr, 0, sizeof addr);
    addr.sun_family = AF_UNIX;
    memcpy(addr.sun_path, path, strlen(path) + 1);
    setsockopt(s, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof timeout);
    setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
    if (connect(s, (struct sockaddr *)&addr, sizeof addr) != 0 ||
        getsockopt(s, SOL_SOCKET, SO_PEERCRED, &cred, &cred_len) != 0 || cred.uid != getuid()) {
        close(s);
        return NOT_REACHED;
    }
    cwd = open(".", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (cwd < 0) {
        close(s);
        return NOT_REACHED;
    }
    int sent = send_request(s, req, cwd);
    close(cwd);
    answer = sent == 0 ? recv_message(s) : NULL;
    if (!answer || strncmp(answer, "pid ", 4) != 0) { /* refused (or gone): nothing ran */
        free(answer);
        close(s);
        return REFUSED;
    }
    char *end;
    long pid = strtol(answer + 4, &end, 10);
    int valid = end != answer + 4 && *end == '\0' && pid > 0 && pid <= INT_MAX;
    free(answer);
    if (!valid) {
        /* never a pid of 0 or less: kill() would signal this process group */
        close(s);
        fprintf(stderr, "winded: error: the server answered without a valid child pid\n");
        *code = 1, *signum = 0;
        return RAN;
    }
    child = (sig_atomic_t)pid;
    static const int forwarded[] = WL_FORWARDED;
    for (size_t i = 0; i < sizeof forwarded / sizeof *forwarded; i++) handle(forwarded[i], pass_on);
    handle(SIGTSTP, stop_both);
    setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &none, sizeof none);
    answer = recv_message(s);
    close(s);
    if (!answer || sscanf(answer, "exit %d %d", code, signum) != 2) {
        *code = 1, *signum = 0; /* sscanf may have set one of them */
        fprintf(stderr, "winded: error: the server ended before its child (pid %ld) reported\n", (long)child);
    }
    free(answer);
    return RAN;
}

int main(int argc, char **argv) {
    const char *argv0 = (const char *)getauxval(AT_EXECFN);
    Buf req = {0};
    if (!argv0) argv0 = argc > 0 ? argv[0] : "winded";
    if (!server_wanted(argc, argv)) run_python(0, argc, argv, argv0);
    if (!build_request(&req, argc, argv, argv0)) {
        free(req.p);
        run_python(0, argc, argv, argv0);
    }
    int code = 0, signum = 0, how = forward(&req, &code, &signum);
    free(req.p);
    if (how != RAN) run_python(how == REFUSED, argc, argv, argv0);
    if (signum) { /* the child died of a signal: so does this process */
        signal(signum, SIG_DFL);
        kill(getpid(), signum);
        return 128 + signum;
    }
    return code;
}
