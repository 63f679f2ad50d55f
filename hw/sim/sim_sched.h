/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file sim_sched.h
 * @brief Discrete-event scheduler on virtual time, and the simulator's random numbers.
 *
 * Time is int64 picoseconds (one DW1000 tick is ~15.65 ps; 2^63 ps is 106 days). Events are
 * (time, function, object, argument); equal times run in the order they were scheduled, so a
 * run is a pure function of its seed and inputs. Anything may schedule events: the chip model,
 * the radio channel, the simulated hosts, and later a world model moving nodes around.
 */
#ifndef SIM_SCHED_H
#define SIM_SCHED_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_PS_PER_US INT64_C(1000000)
#define SIM_PS_PER_S  INT64_C(1000000000000)

typedef void (*sim_event_fn)(void *obj, uint64_t arg, int64_t t_ps);

struct sim_event {
	int64_t t_ps;
	uint64_t order; /**< tie-break: scheduling order */
	sim_event_fn fn;
	void *obj;
	uint64_t arg;
};

/** The event queue: a binary heap that grows as needed (simulation setup, not firmware). */
struct sim_sched {
	struct sim_event *heap;
	size_t len;
	size_t cap;
	uint64_t order;
	int64_t now_ps;
	uint64_t executed;
	bool stop;
};

__attribute__((warn_unused_result)) int sim_sched_init(struct sim_sched *s);
void sim_sched_free(struct sim_sched *s);

/**
 * @brief Schedule @p fn(@p obj, @p arg, t) at @p t_ps (not before now).
 * @retval 0 / -ENOMEM
 */
__attribute__((warn_unused_result)) int sim_sched_at(struct sim_sched *s, int64_t t_ps,
						     sim_event_fn fn, void *obj, uint64_t arg);

/** @brief Run events up to and including @p t_end_ps (or until sim_sched_stop()); now = t_end. */
void sim_sched_run_until(struct sim_sched *s, int64_t t_end_ps);

/** @brief Make sim_sched_run_until() return after the current event. */
void sim_sched_stop(struct sim_sched *s);

/** Random numbers: xoshiro256** seeded through splitmix64 (Blackman and Vigna). */
struct sim_rng {
	uint64_t s[4];
};

void sim_rng_seed(struct sim_rng *r, uint64_t seed);
uint64_t sim_rng_u64(struct sim_rng *r);
/** Uniform in [0, 1). */
double sim_rng_uniform(struct sim_rng *r);
/** Standard normal (Box-Muller, one value per call). */
double sim_rng_normal(struct sim_rng *r);
/** Derive an independent seed from a seed and a stream number. */
uint64_t sim_seed_mix(uint64_t seed, uint64_t stream);

#ifdef __cplusplus
}
#endif
#endif /* SIM_SCHED_H */
