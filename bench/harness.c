/* Times every generated function of one task (make bench; bench/run.py writes the inputs).
 *
 * Built per task with -include <build>/<task>/table.h, which includes the task's header and
 * defines FUNCTIONS as X(<task>_<fn>, "<fn>") entries. For each function: the pool of inputs
 * <pool dir>/<fn>.in (records laid out as the _in struct), a warm-up, then reps x calls timed
 * calls of the typed entry point <task>_<fn>_eval cycling through the pool, one clock read
 * pair per call, allocations counted while timing. Prints one JSON object per line: median
 * and p99 of each repetition and of the middle repetition (timing.h).
 *
 * usage: harness POOL_DIR CALLS REPS
 */
#include "timing.h"

#define X(F, NAME)                                                                         \
  static const F##_in* pool_##F;                                                           \
  static int run_##F(void* ctx, long k) {                                                  \
    static F##_out out;                                                                    \
    static F##_workspace work;                                                             \
    (void)ctx;                                                                             \
    return F##_eval(&pool_##F[k], &out, &work);                                            \
  }                                                                                        \
  static void bench_##F(const char* dir, long calls, int reps, long long overhead) {       \
    char path[4096];                                                                       \
    double* pool = NULL;                                                                   \
    long records;                                                                          \
    snprintf(path, sizeof path, "%s/%s.in", dir, NAME);                                    \
    records = bench_read_doubles(path, &pool) * (long)sizeof(double) / (long)sizeof(F##_in); \
    if (records < 1) { fprintf(stderr, "harness: no inputs in %s\n", path); exit(2); }    \
    pool_##F = (const F##_in*)pool;                                                        \
    bench_time_calls(NAME, run_##F, NULL, records, calls, reps, overhead);                 \
    __libc_free(pool);                                                                     \
  }
FUNCTIONS
#undef X

int main(int argc, char** argv) {
  long calls;
  int reps;
  long long overhead;
  if (argc != 4) { fprintf(stderr, "usage: %s POOL_DIR CALLS REPS\n", argv[0]); return 2; }
  calls = atol(argv[2]);
  reps = atoi(argv[3]);
  if (calls < 1 || reps < 1 || reps > BENCH_MAX_REPS) { fprintf(stderr, "harness: need CALLS >= 1 and 1 <= REPS <= %d\n", BENCH_MAX_REPS); return 2; }
  printf("{\"pinned\": %d, \"timer_overhead_ns\": %lld}\n", bench_pin(), overhead = bench_timer_overhead());
#define X(F, NAME) bench_##F(argv[1], calls, reps, overhead);
  FUNCTIONS
#undef X
  return 0;
}
