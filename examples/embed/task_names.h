/*
 * Names built from the task name, over the generated header <TASK>.h (sizes, port lengths,
 * the joint table, status codes): FN(_dynamics_eval) is panda_dynamics_eval, U(_NQ) PANDA_NQ.
 *
 * The build defines TASK (the task name, the C prefix: panda_rod) and TASK_UPPER (the same in
 * capitals, the prefix of the macros: PANDA_ROD); a preprocessor cannot change case.
 */
#ifndef TASK_NAMES_H
#define TASK_NAMES_H

#if !defined(TASK) || !defined(TASK_UPPER)
#error "define TASK (the generated task's name, e.g. panda) and TASK_UPPER (PANDA) when compiling"
#endif

#define EMBED_STR_(x) #x
#define EMBED_STR(x) EMBED_STR_(x)
#define EMBED_CAT_(a, b) a##b
#define EMBED_CAT(a, b) EMBED_CAT_(a, b)

#include EMBED_STR(TASK.h)

/* FN(_dynamics_eval) -> panda_dynamics_eval;  U(_NQ) -> PANDA_NQ */
#define FN(suffix) EMBED_CAT(TASK, suffix)
#define U(suffix) EMBED_CAT(TASK_UPPER, suffix)

/* In #if an unknown name reads 0: a TASK_UPPER that is not TASK in capitals is caught here. */
#if U(_NQ) + 0 == 0
#error "TASK_UPPER must be TASK in capitals (the prefix of <TASK>_NQ in the generated header)"
#endif

#define NQ U(_NQ)           /* entries of q (Pinocchio layout; 2 per continuous joint) */
#define NV U(_NV)           /* entries of q_dot, tau */
#define NJOINTS U(_NJOINTS) /* joints: one angle (or position) each */
#define STATUS(name) U(EMBED_CAT(_STATUS_, name))
#define JOINTS FN(_joints)

/* A compile-time check (C99 has no _Static_assert). */
#define EMBED_ASSERT(name, cond) typedef char embed_assert_##name[(cond) ? 1 : -1]

#endif /* TASK_NAMES_H */
