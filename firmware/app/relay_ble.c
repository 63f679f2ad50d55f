/* SPDX-License-Identifier: BSD-3-Clause */
#define _GNU_SOURCE /* accept4 */
#include "relay_ble.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#define SETUP_TIMEOUT_MS 2000

static int ble_publish(void *ctx, const lodestone_v1_RangeReport *rep, uint64_t now_us);

static const struct relay_ops ble_ops = {.publish = ble_publish};

void relay_ble_adv_data(uint32_t id, uint8_t adv[31], size_t *adv_len, uint8_t scan[31],
			size_t *scan_len)
{
	char name[24];
	int n = snprintf(name, sizeof(name), "lodestone-tag-%u", (unsigned)id);

	/* Core Supplement Part A §1.1: Complete List of 128-bit Service UUIDs (0x07). */
	adv[0] = 17;
	adv[1] = 0x07;
	memcpy(adv + 2, ls_gatt_service_uuid, 16);
	*adv_len = 18;
	/* §1.2: Complete Local Name (0x09). */
	if (n > 29) {
		n = 29;
	}
	scan[0] = (uint8_t)(n + 1);
	scan[1] = 0x09;
	memcpy(scan + 2, name, (size_t)n);
	*scan_len = (size_t)n + 2;
}

static void publish_stats(struct relay_ble *r)
{
	lodestone_v1_LinkStats st = lodestone_v1_LinkStats_init_zero;

	/* The tag's side of the link in LinkStats terms (PROTOCOL.md "BLE GATT relay"). */
	st.frames_ok = r->stats.sent;
	st.frames_oversize = r->stats.dropped_mtu;
	st.messages_dropped_queue = r->stats.dropped_busy;
	st.messages_lost = r->stats.dropped_off;
	if (gatt_server_set_stats(&r->gatt, &st) != 0) {
		/* cannot happen: Envelope{stats} is at most 124 bytes (GATT_VALUE_MAX) */
	}
}

static void drop_conn(struct relay_ble *r, const char *why)
{
	lg_printf(r->log, LG_INFO, "ble relay: central gone (%s)", why);
	close(r->fd);
	r->fd = -1;
	r->stats.disconnects++;
	gatt_server_connect(&r->gatt);
}

int relay_ble_open(struct relay_ble *r, const char *dev, uint32_t tag_id,
		   const lodestone_v1_BeaconConfig *cfg, gatt_config_fn on_config, void *ctx,
		   const struct lg *log)
{
	char name[33], addr[18];
	uint8_t adv[31], scan[31];
	size_t adv_len, scan_len;
	int idx, ret;

	memset(r, 0, sizeof(*r));
	r->listen_fd = -1;
	r->fd = -1;
	r->mgmt.fd = -1;
	r->tag_id = tag_id;
	r->log = log;
	r->relay.ops = &ble_ops;
	r->relay.ctx = r;
	snprintf(name, sizeof(name), "lodestone-tag-%u", (unsigned)tag_id);
	gatt_server_init(&r->gatt, name);
	r->gatt.on_config = on_config;
	r->gatt.on_config_ctx = ctx;
	if (cfg != NULL && (ret = gatt_server_set_config(&r->gatt, cfg)) != 0) {
		return ret;
	}
	publish_stats(r);
	if ((idx = bt_index_parse(dev)) < 0) {
		return -EINVAL;
	}
	if ((ret = bt_mgmt_open(&r->mgmt, (uint16_t)idx, SETUP_TIMEOUT_MS)) != 0) {
		return ret;
	}
	if ((ret = bt_mgmt_power(&r->mgmt, true, SETUP_TIMEOUT_MS)) != 0) {
		goto fail;
	}
	relay_ble_adv_data(tag_id, adv, &adv_len, scan, &scan_len);
	if ((ret = bt_mgmt_advertise(&r->mgmt, adv, adv_len, scan, scan_len, SETUP_TIMEOUT_MS)) !=
	    0) {
		goto fail;
	}
	if ((r->listen_fd = bt_att_listen(r->mgmt.addr)) < 0) {
		ret = r->listen_fd;
		goto fail;
	}
	bt_addr_format(r->mgmt.addr, addr);
	lg_printf(log, LG_INFO, "ble relay: advertising as %s on hci%d (%s)", name, idx, addr);
	return 0;
fail:
	bt_mgmt_close(&r->mgmt);
	return ret;
}

void relay_ble_close(struct relay_ble *r)
{
	if (r->fd >= 0) {
		close(r->fd);
		r->fd = -1;
	}
	if (r->listen_fd >= 0) {
		close(r->listen_fd);
		r->listen_fd = -1;
	}
	bt_mgmt_close(&r->mgmt);
}

void relay_ble_service(struct relay_ble *r, uint64_t now_us)
{
	(void)now_us;
	for (;;) {
		int fd = r->listen_fd >= 0
				 ? accept4(r->listen_fd, NULL, NULL, SOCK_CLOEXEC | SOCK_NONBLOCK)
				 : -1;

		if (fd < 0) {
			break;
		}
		if (r->fd >= 0) {
			r->stats.refused++;
			close(fd);
			continue;
		}
		r->fd = fd;
		r->greeted = false;
		r->stats.accepted++;
		gatt_server_connect(&r->gatt);
		lg_printf(r->log, LG_INFO, "ble relay: central connected");
	}
	while (r->fd >= 0) {
		uint8_t pdu[LS_ATT_MTU_MAX + 8], rsp[LS_ATT_MTU_MAX];
		ssize_t n = recv(r->fd, pdu, sizeof(pdu), MSG_DONTWAIT);

		if (n == 0) {
			drop_conn(r, "closed");
			break;
		}
		if (n < 0) {
			if (errno != EAGAIN && errno != EINTR) {
				drop_conn(r, strerror(errno));
			}
			break;
		}
		r->stats.pdus_in++;
		publish_stats(r);
		size_t m = gatt_server_handle(&r->gatt, pdu, (size_t)n, rsp, sizeof(rsp));

		if (m > 0 && send(r->fd, rsp, m, MSG_DONTWAIT | MSG_NOSIGNAL) < 0 &&
		    errno != EAGAIN) {
			drop_conn(r, strerror(errno));
			break;
		}
	}
}

/* Notify one envelope; false when dropped. */
static bool notify(struct relay_ble *r, ls_envelope *env)
{
	uint8_t pdu[LS_ATT_MTU_MAX];
	size_t n;
	int ret = gatt_server_notify(&r->gatt, env, pdu, sizeof(pdu), &n);

	if (ret == -ENOTCONN) {
		r->stats.dropped_off++;
		return false;
	}
	if (ret != 0) {
		r->stats.dropped_mtu++;
		return false;
	}
	if (send(r->fd, pdu, n, MSG_DONTWAIT | MSG_NOSIGNAL) != (ssize_t)n) {
		if (errno == EAGAIN || errno == ENOBUFS) {
			r->stats.dropped_busy++;
			/* The seq was used: the phone sees the gap, as for any lost notification. */
			return false;
		}
		drop_conn(r, strerror(errno));
		return false;
	}
	r->stats.sent++;
	return true;
}

static int ble_publish(void *ctx, const lodestone_v1_RangeReport *rep, uint64_t now_us)
{
	struct relay_ble *r = ctx;
	ls_envelope env;

	if (r->fd < 0) {
		r->stats.dropped_off++;
		return 0;
	}
	if (!r->greeted && r->gatt.notify_on) {
		relay_make_hello(&env, r->tag_id, now_us);
		r->greeted = notify(r, &env);
	}
	relay_make_range(&env, rep, now_us);
	(void)notify(r, &env);
	return 0;
}

int relay_ble_pollfds(const struct relay_ble *r, struct pollfd *p, int max)
{
	int n = 0;

	if (r->listen_fd >= 0 && n < max) {
		p[n++] = (struct pollfd){.fd = r->listen_fd, .events = POLLIN};
	}
	if (r->fd >= 0 && n < max) {
		p[n++] = (struct pollfd){.fd = r->fd, .events = POLLIN};
	}
	return n;
}
