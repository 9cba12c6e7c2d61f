/* Shared by the generated-code harness (harness.c) and the Pinocchio pipeline
 * (pinocchio_pipeline.cpp): per-call timing, statistics, pinning and an allocation counter.
 * Header-only, C99 and C++ alike. */
#ifndef HYBRIDGEN_BENCH_TIMING_H
#define HYBRIDGEN_BENCH_TIMING_H

#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Allocation counter: malloc and friends defined here interpose glibc's for the whole
 * process (shared libraries included) and count calls while bench_count_allocs is set. */
#ifdef __cplusplus
#define BENCH_NOEXCEPT noexcept
#else
#define BENCH_NOEXCEPT
#endif
extern void* __libc_malloc(size_t);
extern void* __libc_calloc(size_t, size_t);
extern void* __libc_realloc(void*, size_t);
extern void __libc_free(void*);
static volatile int bench_count_allocs = 0;
static volatile long bench_allocs = 0;
void* malloc(size_t n) BENCH_NOEXCEPT { if (bench_count_allocs) ++bench_allocs; return __libc_malloc(n); }
void* calloc(size_t m, size_t n) BENCH_NOEXCEPT { if (bench_count_allocs) ++bench_allocs; return __libc_calloc(m, n); }
void* realloc(void* p, size_t n) BENCH_NOEXCEPT { if (bench_count_allocs) ++bench_allocs; return __libc_realloc(p, n); }
void free(void* p) BENCH_NOEXCEPT { if (bench_count_allocs && p) ++bench_allocs; __libc_free(p); }

static inline long long bench_now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

/* Warm-up length before each timed function: at least this long and WARMUP_CALLS calls, so
 * that the core has left its idle state (the first 10 ms of calls ran up to 2x slower). */
#define BENCH_WARMUP_NS 300000000LL
#define BENCH_WARMUP_CALLS 20000L

/* Pin the process to the last CPU (0 on failure or where sched_setaffinity is missing). */
static int bench_pin(void) {
#ifdef CPU_SET
  cpu_set_t set;
  long cpus = sysconf(_SC_NPROCESSORS_ONLN);
  int cpu = cpus > 1 ? (int)cpus - 1 : 0;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  if (sched_setaffinity(0, sizeof set, &set) == 0) return 1;
#endif
  return 0;
}

static int bench_cmp(const void* a, const void* b) {
  long long x = *(const long long*)a, y = *(const long long*)b;
  return (x > y) - (x < y);
}

/* Median cost of an empty timed region (subtracted from every sample); 0 in count mode
 * (BENCH_COUNT_ONLY set: nothing is timed, and the sort's data-dependent instruction count
 * would add noise to the counts). */
static long long bench_timer_overhead(void) {
  enum { K = 20001 };
  static long long s[K];
  int k;
  if (getenv("BENCH_COUNT_ONLY")) return 0;
  for (k = 0; k < K; ++k) { long long t0 = bench_now_ns(); s[k] = bench_now_ns() - t0; }
  qsort(s, K, sizeof s[0], bench_cmp);
  return s[K / 2];
}

enum { BENCH_MAX_REPS = 16 };

typedef struct {
  double median_ns, p99_ns, mean_ns;
  double rep_median_ns[BENCH_MAX_REPS], rep_p99_ns[BENCH_MAX_REPS];
  int reps;
  long calls;
} bench_stats;

static int bench_cmp_double(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

/* Statistics of reps x calls samples (ns, timer overhead already removed): median and p99 of
 * each repetition, and the middle repetition's of each (robust to one repetition that a
 * neighbour on the shared machine slowed down); sorts each repetition's samples. */
static bench_stats bench_summarise(long long* samples, long calls, int reps) {
  bench_stats st;
  double medians[BENCH_MAX_REPS], p99s[BENCH_MAX_REPS], sum = 0;
  long k;
  int r;
  memset(&st, 0, sizeof st);
  st.reps = reps;
  st.calls = calls * reps;
  for (k = 0; k < calls * reps; ++k) sum += (double)samples[k];
  st.mean_ns = sum / (double)(calls * reps);
  for (r = 0; r < reps; ++r) {
    long long* s = samples + r * calls;
    qsort(s, (size_t)calls, sizeof s[0], bench_cmp);
    medians[r] = st.rep_median_ns[r] = (double)s[calls / 2];
    p99s[r] = st.rep_p99_ns[r] = (double)s[(long)(0.99 * (double)(calls - 1))];
  }
  qsort(medians, (size_t)reps, sizeof medians[0], bench_cmp_double);
  qsort(p99s, (size_t)reps, sizeof p99s[0], bench_cmp_double);
  st.median_ns = medians[reps / 2];
  st.p99_ns = p99s[reps / 2];
  return st;
}

static void bench_print_list(FILE* f, const char* key, const double* x, int n) {
  int k;
  fprintf(f, ", \"%s\": [", key);
  for (k = 0; k < n; ++k) fprintf(f, "%s%.1f", k ? ", " : "", x[k]);
  fprintf(f, "]");
}

/* The JSON fields of one function's back-to-back timing (the object left open). */
static void bench_print_stats(FILE* f, const char* name, bench_stats st, long allocs, long bad) {
  fprintf(f, "{\"name\": \"%s\", \"median_ns\": %.1f, \"p99_ns\": %.1f, \"mean_ns\": %.1f, "
          "\"calls_per_rep\": %ld, \"calls\": %ld, \"allocations\": %ld, \"status_not_ok\": %ld",
          name, st.median_ns, st.p99_ns, st.mean_ns, st.calls / st.reps, st.calls, allocs, bad);
  bench_print_list(f, "rep_median_ns", st.rep_median_ns, st.reps);
  bench_print_list(f, "rep_p99_ns", st.rep_p99_ns, st.reps);
}

/* Evaluates pool record k of ctx; returns a status (0 OK). */
typedef int (*bench_run)(void* ctx, long k);

/* Whether the comma-separated list BENCH_COLD names ``name``. */
static int bench_cold_wanted(const char* name) {
  const char* list = getenv("BENCH_COLD");
  size_t n = strlen(name);
  while (list && *list) {
    const char* end = strchr(list, ',');
    size_t len = end ? (size_t)(end - list) : strlen(list);
    if (len == n && strncmp(list, name, n) == 0) return 1;
    list = end ? end + 1 : NULL;
  }
  return 0;
}

static volatile unsigned bench_sweep_sink;

/* Reads one byte per 64-byte line of buf[0, bytes): evicts what the caches held before. */
static void bench_sweep(const volatile unsigned char* buf, size_t bytes) {
  unsigned s = 0;
  size_t i;
  for (i = 0; i < bytes; i += 64) s += buf[i];
  bench_sweep_sink += s;
}

/* Cold timing at a 1 kHz cadence: BENCH_COLD_CALLS (default 1000) samples of run(ctx, k %
 * records), each after a 1 ms sleep (``sleep``) and each after a 1 ms sleep then a read sweep
 * over a buffer of BENCH_SWEEP_BYTES (``sweep``; bench/run.py sets it larger than the
 * last-level cache, up to a cap); prints ``, "cold": {...}`` with the median, p99 and mean of
 * each and the mean period between the timed calls. */
static void bench_time_cold(bench_run run, void* ctx, long records, long long overhead) {
  const char* env = getenv("BENCH_COLD_CALLS");
  const char* sweep_env = getenv("BENCH_SWEEP_BYTES");
  long n = env ? atol(env) : 1000, k;
  size_t bytes = sweep_env ? (size_t)atoll(sweep_env) : (size_t)32 << 20;
  const struct timespec pause = {0, 1000000L};
  static unsigned char* buf = NULL;
  static size_t buf_bytes = 0;
  long long* samples;
  int mode;
  if (n < 1) return;
  if (buf_bytes < bytes) {
    __libc_free(buf);
    buf = (unsigned char*)__libc_malloc(bytes);
    if (!buf) { fprintf(stderr, "bench: out of memory for the sweep\n"); exit(2); }
    memset(buf, 1, bytes);
    buf_bytes = bytes;
  }
  samples = (long long*)__libc_malloc(sizeof(long long) * (size_t)n);
  if (!samples) { fprintf(stderr, "bench: out of memory\n"); exit(2); }
  printf(", \"cold\": {\"calls\": %ld, \"sweep_bytes\": %zu", n, bytes);
  for (mode = 0; mode < 2; ++mode) {
    bench_stats st;
    long long first = 0, last = 0;
    for (k = 0; k < n; ++k) {
      long long t0;
      nanosleep(&pause, NULL);
      if (mode == 1) bench_sweep(buf, bytes);
      t0 = bench_now_ns();
      run(ctx, k % records);
      samples[k] = bench_now_ns() - t0 - overhead;
      if (k == 0) first = t0;
      last = t0;
    }
    st = bench_summarise(samples, n, 1);
    printf(", \"%s\": {\"median_ns\": %.1f, \"p99_ns\": %.1f, \"mean_ns\": %.1f, "
           "\"period_ns\": %.0f}", mode ? "sweep" : "sleep", st.median_ns, st.p99_ns,
           st.mean_ns, n > 1 ? (double)(last - first) / (double)(n - 1) : 0.0);
  }
  printf("}");
  __libc_free(samples);
}

/* Time one function the same way on both sides: a warm-up, then reps x calls timed calls of
 * run(ctx, k % records), one clock pair each (overhead subtracted), allocations counted,
 * and where BENCH_COLD names the function the cold samples of bench_time_cold; prints one
 * JSON line. */
static void bench_time_calls(const char* name, bench_run run, void* ctx, long records,
                             long calls, int reps, long long overhead) {
  long long start, *samples;
  long k, bad = 0, allocs;
  int r;
  const char* only = getenv("BENCH_COUNT_ONLY");
  if (only) {  /* count mode (bench/run.py under valgrind): BENCH_COUNT_CALLS untimed calls of
                  the function named BENCH_COUNT_ONLY, nothing for the others; prints how many
                  were refused */
    long n = atol(getenv("BENCH_COUNT_CALLS") ? getenv("BENCH_COUNT_CALLS") : "0");
    if (strcmp(only, name) != 0) return;
    int first = 0;
    for (k = 0; k < n; ++k) {
      int status = run(ctx, k % records);
      if (status < 0 && !bad++) first = status;
    }
    printf("{\"name\": \"%s\", \"count_calls\": %ld, \"refused\": %ld, \"first_refusal\": %d}\n",
           name, n, bad, first);
    return;
  }
  start = bench_now_ns();
  for (k = 0; k < BENCH_WARMUP_CALLS || bench_now_ns() - start < BENCH_WARMUP_NS; ++k)
    run(ctx, k % records);
  samples = (long long*)__libc_malloc(sizeof(long long) * (size_t)(calls * reps));
  if (!samples) { fprintf(stderr, "bench: out of memory\n"); exit(2); }
  bench_allocs = 0;
  bench_count_allocs = 1;
  for (r = 0; r < reps; ++r)
    for (k = 0; k < calls; ++k) {
      long long t0 = bench_now_ns();
      int status = run(ctx, k % records);
      samples[r * calls + k] = bench_now_ns() - t0 - overhead;
      bad += status < 0;  /* refused; a degraded code (> 0: SATURATED, ...) is a valid call */
    }
  bench_count_allocs = 0;
  allocs = bench_allocs;
  bench_print_stats(stdout, name, bench_summarise(samples, calls, reps), allocs, bad);
  if (bench_cold_wanted(name)) bench_time_cold(run, ctx, records, overhead);
  printf("}\n");
  fflush(stdout);
  __libc_free(samples);
}

/* Read a whole binary file of doubles; returns the count (0 on error). */
static long bench_read_doubles(const char* path, double** data) {
  FILE* f = fopen(path, "rb");
  long bytes;
  if (!f) return 0;
  fseek(f, 0, SEEK_END);
  bytes = ftell(f);
  fseek(f, 0, SEEK_SET);
  *data = (double*)__libc_malloc((size_t)bytes);
  if (!*data || fread(*data, 1, (size_t)bytes, f) != (size_t)bytes) { fclose(f); return 0; }
  fclose(f);
  return bytes / (long)sizeof(double);
}

#ifdef __cplusplus
}
#endif
#endif
