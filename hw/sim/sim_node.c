/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>
#include <stdio.h>
#include <unistd.h>

#include "sim_channel.h"
#include "sim_node.h"
#include "twr.h"

static void stamp(void *ctx, char *buf, size_t cap)
{
	const struct sim_node *s = ctx;

	snprintf(buf, cap, "[%10.6f]", (double)s->host.t_ps * 1e-12);
}

int sim_node_init(struct sim_node *s, int idx, const struct dw1000_model_params *mp,
		  struct sim_sched *sched, struct sim_channel *ch, const struct sim_host_params *hp,
		  uint64_t host_seed, struct sim_pos pos, int64_t boot_ps)
{
	int ret = dw1000_model_init(&s->chip, mp, sched, ch, idx);

	if (ret != 0) {
		return ret;
	}
	if (sim_channel_add(ch, &s->chip, pos) != idx) {
		return -ENOSPC;
	}
	sim_host_init(&s->host, &s->chip, sched, hp, host_seed, sim_node_wake, s);
	lg_init(&s->log, s->cfg.log_level > 0 ? STDERR_FILENO : -1, s->cfg.log_level, s->cfg.name);
	s->log.journal = false;
	s->log.stamp = stamp;
	s->log.stamp_ctx = s;
	sim_host_wake_at(&s->host, boot_ps);
	return 0;
}

void sim_node_free(struct sim_node *s)
{
	dw1000_model_free(&s->chip);
}

void sim_node_wake(void *obj, int64_t t_ps)
{
	struct sim_node *s = obj;
	uint64_t next_us = TWR_NO_TIMEOUT;

	if (s->failed) {
		return;
	}
	sim_host_begin(&s->host, t_ps);
	if (!s->started) {
		int ret = node_start(&s->fw, &s->cfg, &sim_hal_ops, &s->host, s->relay, &s->log);

		if (ret != 0) {
			s->failed = true;
			sim_host_end(&s->host);
			return;
		}
		if (s->on_range != NULL) {
			s->fw.on_range = s->on_range;
			s->fw.on_range_ctx = s->on_range_ctx;
		}
		s->started = true;
		next_us = s->fw.twr_deadline_us;
		if (s->fw.health_at_us < next_us) {
			next_us = s->fw.health_at_us;
		}
	} else {
		if (node_service(&s->fw, &next_us) != 0) {
			next_us = (uint64_t)(t_ps / SIM_PS_PER_US) + 1000u;
		}
	}
	sim_host_end(&s->host);
	if (next_us != TWR_NO_TIMEOUT) {
		sim_host_wake_at(&s->host, (int64_t)next_us * SIM_PS_PER_US);
	}
	if (dw1000_model_irq(&s->chip)) {
		/* Still asserted (an event came in while we worked): the loop looks again. */
		sim_host_wake_at(&s->host, s->host.busy_until_ps);
	}
}
