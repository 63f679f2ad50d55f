/* SPDX-License-Identifier: BSD-3-Clause */
#define _GNU_SOURCE
#include "can_backbone.h"

#include <errno.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/isotp.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "ls_link.h"

const char *can_bus_state_name(enum can_bus_state s)
{
	switch (s) {
	case CAN_BUS_UP:
		return "up";
	case CAN_BUS_OFF:
		return "bus-off";
	default:
		return "down";
	}
}

static void set_state(struct can_backbone *b, enum can_bus_state s, const char *why)
{
	if (b->state != s) {
		lg_printf(b->log, s == CAN_BUS_UP ? LG_INFO : LG_WARN, "can %s: %s%s%s", b->ifname,
			  can_bus_state_name(s), why ? ": " : "", why ? why : "");
	}
	b->state = s;
}

static void close_sockets(struct can_backbone *b)
{
	if (b->fd >= 0) {
		close(b->fd);
		b->fd = -1;
	}
	if (b->err_fd >= 0) {
		close(b->err_fd);
		b->err_fd = -1;
	}
}

static void fault(struct can_backbone *b, enum can_bus_state s, const char *why, uint64_t now)
{
	close_sockets(b);
	set_state(b, s, why);
	b->retry_us = now + CAN_BACKBONE_RETRY_US;
}

static int try_open(struct can_backbone *b)
{
	struct sockaddr_can a;
	unsigned idx = if_nametoindex(b->ifname);

	if (idx == 0) {
		return -ENODEV;
	}
	memset(&a, 0, sizeof(a));
	a.can_family = AF_CAN;
	a.can_ifindex = (int)idx;
	a.can_addr.tp.tx_id = ls_can_beacon_tx_id(b->id);
	a.can_addr.tp.rx_id = ls_can_beacon_rx_id(b->id);
	b->fd = socket(PF_CAN, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_ISOTP);
	if (b->fd < 0) {
		return -errno;
	}
	if (bind(b->fd, (struct sockaddr *)&a, sizeof(a)) != 0) {
		int e = -errno;

		close_sockets(b);
		return e;
	}
	/* Controller errors only: no data frames on this socket. */
	can_err_mask_t mask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_RESTARTED;

	b->err_fd = socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
	if (b->err_fd >= 0) {
		struct sockaddr_can r;

		memset(&r, 0, sizeof(r));
		r.can_family = AF_CAN;
		r.can_ifindex = (int)idx;
		if (setsockopt(b->err_fd, SOL_CAN_RAW, CAN_RAW_FILTER, NULL, 0) != 0 ||
		    setsockopt(b->err_fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof(mask)) !=
			    0 ||
		    bind(b->err_fd, (struct sockaddr *)&r, sizeof(r)) != 0) {
			close(b->err_fd);
			b->err_fd = -1;
		}
	}
	return 0;
}

int can_backbone_open(struct can_backbone *b, const char *ifname, uint32_t id, uint32_t period_ms,
		      can_health_fn fill_health, can_config_fn on_config, void *ctx,
		      const struct lg *log)
{
	memset(b, 0, sizeof(*b));
	b->fd = -1;
	b->err_fd = -1;
	if (strlen(ifname) == 0 || strlen(ifname) >= sizeof(b->ifname) ||
	    strlen(ifname) >= IFNAMSIZ || id > LS_CAN_MAX_BEACON) {
		return -EINVAL;
	}
	snprintf(b->ifname, sizeof(b->ifname), "%s", ifname);
	b->id = id;
	b->period_us = (period_ms ? period_ms : 1000u) * 1000u;
	b->fill_health = fill_health;
	b->on_config = on_config;
	b->ctx = ctx;
	b->log = log;
	b->state = CAN_BUS_DOWN;
	return 0;
}

void can_backbone_close(struct can_backbone *b)
{
	close_sockets(b);
	b->state = CAN_BUS_DOWN;
}

static void send_health(struct can_backbone *b, uint64_t now)
{
	ls_envelope env;
	uint8_t buf[LS_CAN_MAX_MESSAGE];
	size_t n;

	memset(&env, 0, sizeof(env));
	env.seq = b->seq + 1u;
	env.sent_us = now;
	env.which_body = lodestone_v1_Envelope_beacon_health_tag;
	if (b->fill_health != NULL) {
		b->fill_health(b->ctx, &env.body.beacon_health, now);
	}
	env.body.beacon_health.id = b->id;
	if (ls_msg_encode(&env, buf, sizeof(buf), &n) != 0) {
		return;
	}
	if (write(b->fd, buf, n) == (ssize_t)n) {
		b->seq++;
		b->stats.health_sent++;
		return;
	}
	if (errno == EAGAIN) {
		return; /* the previous transfer is still going: skip this one */
	}
	b->stats.send_errors++;
	fault(b, CAN_BUS_DOWN, strerror(errno), now);
}

static void receive(struct can_backbone *b, uint64_t now)
{
	uint8_t buf[LS_CAN_MAX_MESSAGE];

	while (b->fd >= 0) {
		ssize_t n = read(b->fd, buf, sizeof(buf));
		ls_envelope env;

		if (n < 0) {
			if (errno == EAGAIN || errno == EINTR) {
				return;
			}
			/* A failed transfer of ours reports here too (ECOMM, ETIMEDOUT). */
			b->stats.send_errors++;
			fault(b, CAN_BUS_DOWN, strerror(errno), now);
			return;
		}
		if (ls_msg_decode(buf, (size_t)n, &env) != 0 ||
		    env.which_body != lodestone_v1_Envelope_beacon_config_tag) {
			b->stats.malformed++;
			continue;
		}
		const lodestone_v1_BeaconConfig *c = &env.body.beacon_config;

		if (c->id != b->id || (b->on_config != NULL && b->on_config(b->ctx, c) != 0)) {
			b->stats.configs_refused++;
			lg_printf(b->log, LG_WARN, "can: config version %u refused",
				  (unsigned)c->config_version);
			continue;
		}
		b->stats.configs++;
		lg_printf(b->log, LG_INFO, "can: config version %u applied",
			  (unsigned)c->config_version);
		/* The gateway waits for the echo: send health now rather than in a second. */
		b->next_health_us = now;
	}
}

static void receive_errors(struct can_backbone *b, uint64_t now)
{
	struct can_frame f;

	while (b->err_fd >= 0) {
		ssize_t n = read(b->err_fd, &f, sizeof(f));

		if (n != (ssize_t)sizeof(f)) {
			return;
		}
		if (!(f.can_id & CAN_ERR_FLAG)) {
			continue;
		}
		if (f.can_id & CAN_ERR_BUSOFF) {
			b->stats.bus_off++;
			fault(b, CAN_BUS_OFF, "controller reported bus-off", now);
			return;
		}
		if (f.can_id & CAN_ERR_RESTARTED) {
			continue;
		}
		b->stats.bus_errors++;
	}
}

void can_backbone_service(struct can_backbone *b, uint64_t now_us)
{
	if (b->fd < 0) {
		if (now_us < b->retry_us) {
			return;
		}
		int ret = try_open(b);

		if (ret != 0) {
			fault(b, b->state, strerror(-ret), now_us);
			return;
		}
		b->stats.opens++;
		set_state(b, CAN_BUS_UP, NULL);
		b->next_health_us = now_us;
	}
	receive_errors(b, now_us);
	receive(b, now_us);
	if (b->fd >= 0 && now_us >= b->next_health_us) {
		send_health(b, now_us);
		b->next_health_us = now_us + b->period_us;
	}
}

uint64_t can_backbone_next_us(const struct can_backbone *b)
{
	return b->fd < 0 ? b->retry_us : b->next_health_us;
}

int can_backbone_pollfds(const struct can_backbone *b, struct pollfd *p, int max)
{
	int n = 0;

	if (b->fd >= 0 && n < max) {
		p[n++] = (struct pollfd){.fd = b->fd, .events = POLLIN};
	}
	if (b->err_fd >= 0 && n < max) {
		p[n++] = (struct pollfd){.fd = b->err_fd, .events = POLLIN};
	}
	return n;
}
