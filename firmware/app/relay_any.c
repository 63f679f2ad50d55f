/* SPDX-License-Identifier: BSD-3-Clause */
#include "relay_any.h"

#include <errno.h>
#include <string.h>

int relay_any_open(struct relay_any *r, const char *spec, uint32_t tag_id,
		   const lodestone_v1_BeaconConfig *cfg, gatt_config_fn on_config, void *ctx,
		   const struct lg *log)
{
	int kind = relay_kind_of(spec), ret;

	r->kind = RELAY_NONE;
	switch (kind) {
	case RELAY_NONE:
		return 0;
	case RELAY_SOCKET:
		ret = relay_socket_open(&r->u.sock, spec, tag_id, log);
		break;
	case RELAY_HID:
		ret = relay_hid_open(&r->u.hid, spec + 4, tag_id, log);
		break;
	case RELAY_BLE:
		ret = relay_ble_open(&r->u.ble, spec + 4, tag_id, cfg, on_config, ctx, log);
		break;
	default:
		return -EINVAL;
	}
	if (ret == 0) {
		r->kind = (enum relay_kind)kind;
	}
	return ret;
}

struct relay *relay_any_relay(struct relay_any *r)
{
	switch (r->kind) {
	case RELAY_SOCKET:
		return &r->u.sock.relay;
	case RELAY_HID:
		return &r->u.hid.relay;
	case RELAY_BLE:
		return &r->u.ble.relay;
	default:
		return NULL;
	}
}

int relay_any_pollfds(const struct relay_any *r, struct pollfd *p, int max)
{
	switch (r->kind) {
	case RELAY_SOCKET:
		return relay_socket_pollfds(&r->u.sock, p, max);
	case RELAY_HID:
		return relay_hid_pollfds(&r->u.hid, p, max);
	case RELAY_BLE:
		return relay_ble_pollfds(&r->u.ble, p, max);
	default:
		return 0;
	}
}

void relay_any_service(struct relay_any *r, uint64_t now_us)
{
	switch (r->kind) {
	case RELAY_SOCKET:
		relay_socket_service(&r->u.sock, now_us);
		break;
	case RELAY_HID:
		relay_hid_service(&r->u.hid, now_us);
		break;
	case RELAY_BLE:
		relay_ble_service(&r->u.ble, now_us);
		break;
	default:
		break;
	}
}

void relay_any_close(struct relay_any *r)
{
	switch (r->kind) {
	case RELAY_SOCKET:
		relay_socket_close(&r->u.sock);
		break;
	case RELAY_HID:
		relay_hid_close(&r->u.hid);
		break;
	case RELAY_BLE:
		relay_ble_close(&r->u.ble);
		break;
	default:
		break;
	}
	r->kind = RELAY_NONE;
}
