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

/* Median cost of an empty timed region (subtracted from every sample). */
static long long bench_timer_overhead(void) {
  enum { K = 20001 };
  static long long s[K];
  int k;
  for (k = 0; k < K; ++k) { long long t0 = bench_now_ns(); s[k] = bench_now_ns() - t0; }
  qsort(s, K, sizeof s[0], bench_cmp);
  return s[K / 2];
}

typedef struct {
  double median_ns, p99_ns, mean_ns, min_rep_median_ns, max_rep_median_ns;
  long calls;
} bench_stats;

/* Statistics of reps x calls samples (ns, timer overhead already removed); sorts each rep. */
static bench_stats bench_summarise(long long* samples, long calls, int reps) {
  bench_stats st;
  long n = calls * reps, k;
  int r;
  double sum = 0;
  st.min_rep_median_ns = 1e300;
  st.max_rep_median_ns = 0;
  for (r = 0; r < reps; ++r) {
    double m;
    qsort(samples + r * calls, (size_t)calls, sizeof samples[0], bench_cmp);
    m = (double)samples[r * calls + calls / 2];
    if (m < st.min_rep_median_ns) st.min_rep_median_ns = m;
    if (m > st.max_rep_median_ns) st.max_rep_median_ns = m;
  }
  for (k = 0; k < n; ++k) sum += (double)samples[k];
  qsort(samples, (size_t)n, sizeof samples[0], bench_cmp);
  st.median_ns = (double)samples[n / 2];
  st.p99_ns = (double)samples[(long)(0.99 * (double)(n - 1))];
  st.mean_ns = sum / (double)n;
  st.calls = n;
  return st;
}

static void bench_print_stats(FILE* f, const char* name, bench_stats st, long allocs, long bad) {
  fprintf(f, "{\"name\": \"%s\", \"median_ns\": %.1f, \"p99_ns\": %.1f, \"mean_ns\": %.1f, "
          "\"min_rep_median_ns\": %.1f, \"max_rep_median_ns\": %.1f, \"calls\": %ld, "
          "\"allocations\": %ld, \"status_not_ok\": %ld}",
          name, st.median_ns, st.p99_ns, st.mean_ns, st.min_rep_median_ns, st.max_rep_median_ns,
          st.calls, allocs, bad);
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
