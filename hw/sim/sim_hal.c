/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>
#include <math.h>
#include <string.h>

#include "sim_hal.h"

void sim_host_params_default(struct sim_host_params *p)
{
	/* A Pi Zero (ARM1176 at 1 GHz) with spidev: ~10 us per ioctl, 50-80 us from a GPIO edge
	 * to a poll() returning in user space. */
	p->spi_overhead_us = 10.0;
	p->irq_latency_us = 50.0;
	p->irq_jitter_us = 30.0;
	p->time_call_us = 0.2;
}

static void wake_event(void *obj, uint64_t arg, int64_t t_ps)
{
	struct sim_host *h = obj;

	if (arg != h->wake_gen) {
		return; /* superseded by an earlier wake */
	}
	h->wake_at_ps = INT64_MAX;
	h->wake(h->wake_obj, t_ps);
}

void sim_host_wake_at(struct sim_host *h, int64_t t_ps)
{
	if (h->wake == NULL) {
		return; /* driven by hand (unit tests) */
	}
	if (t_ps < h->busy_until_ps) {
		t_ps = h->busy_until_ps;
	}
	if (t_ps >= h->wake_at_ps) {
		return;
	}
	h->wake_at_ps = t_ps;
	h->wake_gen++;
	if (sim_sched_at(h->sched, t_ps, wake_event, h, h->wake_gen) != 0) {
		h->wake_at_ps = INT64_MAX;
	}
}

static void irq_changed(void *obj, bool level, int64_t t_ps)
{
	struct sim_host *h = obj;

	if (!level) {
		return;
	}
	double lat = h->p.irq_latency_us + h->p.irq_jitter_us * sim_rng_uniform(&h->rng);

	sim_host_wake_at(h, t_ps + (int64_t)(lat * 1e6));
}

void sim_host_init(struct sim_host *h, struct dw1000_model *chip, struct sim_sched *sched,
		   const struct sim_host_params *p, uint64_t seed,
		   void (*wake)(void *obj, int64_t t_ps), void *wake_obj)
{
	memset(h, 0, sizeof(*h));
	h->chip = chip;
	h->sched = sched;
	h->p = *p;
	sim_rng_seed(&h->rng, seed);
	h->wake = wake;
	h->wake_obj = wake_obj;
	h->wake_at_ps = INT64_MAX;
	h->t_ps = sched->now_ps;
	dw1000_model_set_irq(chip, irq_changed, h);
}

void sim_host_begin(struct sim_host *h, int64_t t_ps)
{
	h->t_ps = t_ps > h->busy_until_ps ? t_ps : h->busy_until_ps;
}

void sim_host_end(struct sim_host *h)
{
	h->busy_until_ps = h->t_ps;
}

static int sim_spi(void *ctx, uint32_t speed_hz, const uint8_t *hdr, size_t hdr_len,
		   const uint8_t *tx, uint8_t *rx, size_t len)
{
	struct sim_host *h = ctx;
	const double bits = 8.0 * (double)(hdr_len + len);

	h->spi_calls++;
	h->t_ps += (int64_t)(h->p.spi_overhead_us * 1e6 + bits * 1e12 / (double)speed_hz);
	if (h->fail_from != 0 && h->spi_calls >= h->fail_from &&
	    h->spi_calls < h->fail_from + h->fail_count) {
		h->spi_failures++;
		return -EIO;
	}
	return dw1000_model_spi(h->chip, h->t_ps, speed_hz, hdr, hdr_len, tx, rx, len);
}

static int sim_reset(void *ctx, bool asserted)
{
	struct sim_host *h = ctx;

	h->t_ps += SIM_PS_PER_US; /* a GPIO ioctl */
	dw1000_model_reset_line(h->chip, h->t_ps, asserted);
	return 0;
}

static int sim_irq_wait(void *ctx, uint32_t timeout_us)
{
	struct sim_host *h = ctx;

	if (dw1000_model_irq(h->chip)) {
		return 0;
	}
	/* Inside a service call nothing else runs: a wait with the line low is a sleep. */
	h->t_ps += (int64_t)timeout_us * SIM_PS_PER_US;
	return -ETIMEDOUT;
}

static int sim_time(void *ctx, uint64_t *now_us)
{
	struct sim_host *h = ctx;

	h->t_ps += (int64_t)(h->p.time_call_us * 1e6);
	*now_us = (uint64_t)(h->t_ps / SIM_PS_PER_US);
	return 0;
}

const struct dw1000_hal_ops sim_hal_ops = {
	.spi_transfer = sim_spi,
	.reset_set = sim_reset,
	.irq_wait = sim_irq_wait,
	.time_us = sim_time,
};
