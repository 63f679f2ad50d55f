/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "sim_sched.h"

int sim_sched_init(struct sim_sched *s)
{
	memset(s, 0, sizeof(*s));
	s->cap = 1024;
	s->heap = calloc(s->cap, sizeof(*s->heap));
	return s->heap == NULL ? -ENOMEM : 0;
}

void sim_sched_free(struct sim_sched *s)
{
	free(s->heap);
	memset(s, 0, sizeof(*s));
}

static bool before(const struct sim_event *a, const struct sim_event *b)
{
	return a->t_ps < b->t_ps || (a->t_ps == b->t_ps && a->order < b->order);
}

int sim_sched_at(struct sim_sched *s, int64_t t_ps, sim_event_fn fn, void *obj, uint64_t arg)
{
	if (t_ps < s->now_ps) {
		t_ps = s->now_ps;
	}
	if (s->len == s->cap) {
		struct sim_event *h = realloc(s->heap, 2 * s->cap * sizeof(*h));

		if (h == NULL) {
			return -ENOMEM;
		}
		s->heap = h;
		s->cap *= 2;
	}
	size_t i = s->len++;
	struct sim_event e = {t_ps, s->order++, fn, obj, arg};

	while (i > 0) {
		size_t p = (i - 1) / 2;

		if (!before(&e, &s->heap[p])) {
			break;
		}
		s->heap[i] = s->heap[p];
		i = p;
	}
	s->heap[i] = e;
	return 0;
}

static struct sim_event pop(struct sim_sched *s)
{
	struct sim_event top = s->heap[0];
	struct sim_event last = s->heap[--s->len];
	size_t i = 0;

	for (;;) {
		size_t c = 2 * i + 1;

		if (c >= s->len) {
			break;
		}
		if (c + 1 < s->len && before(&s->heap[c + 1], &s->heap[c])) {
			c++;
		}
		if (!before(&s->heap[c], &last)) {
			break;
		}
		s->heap[i] = s->heap[c];
		i = c;
	}
	if (s->len > 0) {
		s->heap[i] = last;
	}
	return top;
}

void sim_sched_run_until(struct sim_sched *s, int64_t t_end_ps)
{
	s->stop = false;
	while (s->len > 0 && s->heap[0].t_ps <= t_end_ps && !s->stop) {
		struct sim_event e = pop(s);

		s->now_ps = e.t_ps;
		s->executed++;
		e.fn(e.obj, e.arg, e.t_ps);
	}
	if (!s->stop && s->now_ps < t_end_ps) {
		s->now_ps = t_end_ps;
	}
}

void sim_sched_stop(struct sim_sched *s)
{
	s->stop = true;
}

static uint64_t splitmix64(uint64_t *x)
{
	uint64_t z = (*x += UINT64_C(0x9E3779B97F4A7C15));

	z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
	z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
	return z ^ (z >> 31);
}

uint64_t sim_seed_mix(uint64_t seed, uint64_t stream)
{
	uint64_t x = seed ^ (stream * UINT64_C(0xD1B54A32D192ED03));

	return splitmix64(&x);
}

void sim_rng_seed(struct sim_rng *r, uint64_t seed)
{
	uint64_t x = seed;

	for (int i = 0; i < 4; i++) {
		r->s[i] = splitmix64(&x);
	}
}

static uint64_t rotl(uint64_t x, int k)
{
	return (x << k) | (x >> (64 - k));
}

uint64_t sim_rng_u64(struct sim_rng *r)
{
	uint64_t *s = r->s;
	const uint64_t result = rotl(s[1] * 5, 7) * 9;
	const uint64_t t = s[1] << 17;

	s[2] ^= s[0];
	s[3] ^= s[1];
	s[1] ^= s[2];
	s[0] ^= s[3];
	s[2] ^= t;
	s[3] = rotl(s[3], 45);
	return result;
}

double sim_rng_uniform(struct sim_rng *r)
{
	return (double)(sim_rng_u64(r) >> 11) * 0x1.0p-53;
}

double sim_rng_normal(struct sim_rng *r)
{
	double u1 = sim_rng_uniform(r), u2 = sim_rng_uniform(r);

	if (u1 < 1e-300) {
		u1 = 1e-300;
	}
	return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}
