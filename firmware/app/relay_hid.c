/* SPDX-License-Identifier: BSD-3-Clause */
#define _GNU_SOURCE /* O_CLOEXEC */
#include "relay_hid.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

static int hid_publish(void *ctx, const lodestone_v1_RangeReport *rep, uint64_t now_us);

static const struct relay_ops hid_ops = {.publish = hid_publish};

static void try_open(struct relay_hid *r, uint64_t now_us)
{
	r->fd = open(r->path, O_WRONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
	if (r->fd < 0) {
		if (r->stats.open_errors++ == 0) {
			lg_printf(r->log, LG_WARN, "hid relay %s: %s (retrying every second)",
				  r->path, strerror(errno));
		}
		r->retry_us = now_us + RELAY_HID_RETRY_US;
		return;
	}
	lg_printf(r->log, LG_INFO, "hid relay on %s", r->path);
}

/* Queue one envelope, numbered in the current stream; false when dropped. */
static bool enqueue(struct relay_hid *r, ls_envelope *env)
{
	bool stripped = false;
	uint8_t *slot;

	if (r->len == RELAY_HID_QUEUE) {
		r->stats.dropped_full++;
		return false;
	}
	env->seq = r->seq + 1u;
	slot = r->q[(r->head + r->len) % RELAY_HID_QUEUE];
	if (ls_hid_encode(env, slot, &stripped) != 0) {
		r->stats.dropped_size++;
		return false;
	}
	r->seq++;
	r->len++;
	if (stripped) {
		r->stats.stripped++;
	}
	return true;
}

static void new_stream(struct relay_hid *r, uint64_t now_us)
{
	ls_envelope env;

	r->seq = 0;
	r->len = 0; /* what was queued for the old host is stale */
	relay_make_hello(&env, r->tag_id, now_us);
	if (enqueue(r, &env)) {
		r->stats.streams++;
	}
}

void relay_hid_service(struct relay_hid *r, uint64_t now_us)
{
	if (r->fd < 0) {
		if (now_us < r->retry_us) {
			return;
		}
		try_open(r, now_us);
		if (r->fd < 0) {
			return;
		}
	}
	while (r->len > 0) {
		ssize_t n = write(r->fd, r->q[r->head], LS_HID_REPORT_LEN);

		if (n == (ssize_t)LS_HID_REPORT_LEN) {
			r->head = (r->head + 1u) % RELAY_HID_QUEUE;
			r->len--;
			r->stats.sent++;
			if (!r->host_present) {
				lg_printf(r->log, LG_INFO, "hid relay: host present");
			}
			r->host_present = true;
			continue;
		}
		if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
			return; /* the host has not polled the last one yet */
		}
		if (n < 0 && (errno == ESHUTDOWN || errno == ECONNRESET || errno == EPIPE)) {
			/* No configured host: what waits is stale, the next report starts anew. */
			if (r->host_present) {
				lg_printf(r->log, LG_INFO, "hid relay: host gone (%s)",
					  strerror(errno));
			}
			r->stats.host_absent += r->len;
			r->len = 0;
			r->host_present = false;
			r->seq = 0;
			return;
		}
		/* The node went away (gadget torn down): reopen later. */
		lg_printf(r->log, LG_WARN, "hid relay %s: write: %s", r->path,
			  n < 0 ? strerror(errno) : "short write");
		close(r->fd);
		r->fd = -1;
		r->retry_us = now_us + RELAY_HID_RETRY_US;
		r->stats.host_absent += r->len;
		r->len = 0;
		r->seq = 0;
		return;
	}
}

static int hid_publish(void *ctx, const lodestone_v1_RangeReport *rep, uint64_t now_us)
{
	struct relay_hid *r = ctx;
	ls_envelope env;

	if (r->fd < 0) {
		r->stats.host_absent++;
		return 0;
	}
	if (r->seq == 0) {
		new_stream(r, now_us);
	}
	relay_make_range(&env, rep, now_us);
	(void)enqueue(r, &env);
	relay_hid_service(r, now_us);
	return 0;
}

int relay_hid_open(struct relay_hid *r, const char *path, uint32_t tag_id, const struct lg *log)
{
	memset(r, 0, sizeof(*r));
	r->fd = -1;
	if (path[0] == '\0' || strlen(path) >= sizeof(r->path)) {
		return -EINVAL;
	}
	snprintf(r->path, sizeof(r->path), "%s", path);
	r->tag_id = tag_id;
	r->log = log;
	r->relay.ops = &hid_ops;
	r->relay.ctx = r;
	try_open(r, 0);
	return 0;
}

void relay_hid_close(struct relay_hid *r)
{
	if (r->fd >= 0) {
		close(r->fd);
		r->fd = -1;
	}
}

int relay_hid_pollfds(const struct relay_hid *r, struct pollfd *p, int max)
{
	if (r->fd < 0 || r->len == 0 || max < 1) {
		return 0;
	}
	p[0] = (struct pollfd){.fd = r->fd, .events = POLLOUT};
	return 1;
}
