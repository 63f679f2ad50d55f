/* SPDX-License-Identifier: BSD-3-Clause */
#include "gatt_server.h"

#include <assert.h>
#include <errno.h>
#include <string.h>

/* Core v5.3 Vol 3 Part F (ATT) and Part G (GATT); section numbers below refer to them. */

enum perm {
	P_READ = 1,
	P_WRITE = 2,
};

enum kind {
	K_STATIC,
	K_NAME,
	K_CONFIG,
	K_STATS,
	K_CCCD,
	K_NOTIFY_ONLY, /* the range value: notify, not readable (§3.3.1.1 properties) */
	K_DECL,        /* characteristic declaration: properties, value handle, UUID */
};

struct attr {
	uint16_t type16;        /* 0 when type128 is set */
	const uint8_t *type128; /* characteristic value of one of ours */
	uint8_t perm;
	uint8_t kind;
	const uint8_t *value; /* K_STATIC; K_DECL: the characteristic's UUID */
	uint8_t value_len;    /* K_DECL: 2 or 16 */
	uint8_t props;        /* K_DECL */
	uint16_t group_end;   /* service declarations */
};

#define LE16(v) (uint8_t)((v)&0xFFu), (uint8_t)((v) >> 8)

static const uint8_t u_gap[] = {LE16(LS_UUID_GAP_SERVICE)};
static const uint8_t u_gatt[] = {LE16(LS_UUID_GATT_SERVICE)};
static const uint8_t u_name[] = {LE16(LS_UUID_DEVICE_NAME)};
static const uint8_t u_appearance[] = {LE16(LS_UUID_APPEARANCE)};
static const uint8_t v_appearance[] = {LE16(0x0000)}; /* "unknown" (Assigned Numbers §2.6) */

#define SERVICE(uuid, n, end)                                                    \
	{                                                                        \
		LS_UUID_PRIMARY_SERVICE, NULL, P_READ, K_STATIC, uuid, n, 0, end \
	}
#define DECL(uuid, n, p)                                                    \
	{                                                                   \
		LS_UUID_CHARACTERISTIC, NULL, P_READ, K_DECL, uuid, n, p, 0 \
	}

/* The attribute table of PROTOCOL.md "BLE GATT relay", indexed by handle. */
static const struct attr table[GATT_H_LAST + 1] = {
	[GATT_H_GAP] = SERVICE(u_gap, 2, GATT_H_APPEARANCE),
	[GATT_H_NAME_DECL] = DECL(u_name, 2, LS_GATT_PROP_READ),
	[GATT_H_NAME] = {LS_UUID_DEVICE_NAME, NULL, P_READ, K_NAME, NULL, 0, 0, 0},
	[GATT_H_APPEARANCE_DECL] = DECL(u_appearance, 2, LS_GATT_PROP_READ),
	[GATT_H_APPEARANCE] = {LS_UUID_APPEARANCE, NULL, P_READ, K_STATIC, v_appearance, 2, 0, 0},
	[GATT_H_GATT] = SERVICE(u_gatt, 2, GATT_H_GATT),
	[GATT_H_LODESTONE] = SERVICE(ls_gatt_service_uuid, 16, GATT_H_LAST),
	[GATT_H_RANGE_DECL] = DECL(ls_gatt_range_uuid, 16, LS_GATT_PROP_NOTIFY),
	[GATT_H_RANGE] = {0, ls_gatt_range_uuid, 0, K_NOTIFY_ONLY, NULL, 0, 0, 0},
	[GATT_H_RANGE_CCCD] = {LS_UUID_CCCD, NULL, P_READ | P_WRITE, K_CCCD, NULL, 0, 0, 0},
	[GATT_H_CONFIG_DECL] =
		DECL(ls_gatt_config_uuid, 16, LS_GATT_PROP_READ | LS_GATT_PROP_WRITE),
	[GATT_H_CONFIG] = {0, ls_gatt_config_uuid, P_READ | P_WRITE, K_CONFIG, NULL, 0, 0, 0},
	[GATT_H_STATS_DECL] = DECL(ls_gatt_stats_uuid, 16, LS_GATT_PROP_READ),
	[GATT_H_STATS] = {0, ls_gatt_stats_uuid, P_READ, K_STATS, NULL, 0, 0, 0},
};

static uint16_t rd16(const uint8_t *p)
{
	return (uint16_t)(p[0] | (p[1] << 8));
}

static void wr16(uint8_t *p, uint16_t v)
{
	p[0] = (uint8_t)(v & 0xFFu);
	p[1] = (uint8_t)(v >> 8);
}

/* The attribute's value now; *len its length. @p tmp: room for values built on the fly. */
static const uint8_t *value_of(const struct gatt_server *s, uint16_t h, size_t *len,
			       uint8_t tmp[19])
{
	const struct attr *a = &table[h];

	switch (a->kind) {
	case K_DECL:
		/* §3.3.1: properties, value handle (the next one), UUID. */
		tmp[0] = a->props;
		wr16(tmp + 1, (uint16_t)(h + 1u));
		memcpy(tmp + 3, a->value, a->value_len);
		*len = 3u + a->value_len;
		return tmp;
	case K_NAME:
		*len = strlen(s->name);
		return (const uint8_t *)s->name;
	case K_CONFIG:
		*len = s->config_len;
		return s->config;
	case K_STATS:
		*len = s->stats_len;
		return s->stats_value;
	case K_CCCD:
		tmp[0] = s->notify_on ? 1u : 0u;
		tmp[1] = 0;
		*len = 2;
		return tmp;
	case K_NOTIFY_ONLY:
		*len = 0;
		return NULL;
	default:
		*len = a->value_len;
		return a->value;
	}
}

/* The attribute type as on the air: 2 or 16 bytes into @p out. */
static size_t type_of(uint16_t h, uint8_t out[16])
{
	const struct attr *a = &table[h];

	if (a->type128 != NULL) {
		memcpy(out, a->type128, 16);
		return 16;
	}
	wr16(out, a->type16);
	return 2;
}

static bool type_is(uint16_t h, const uint8_t *uuid, size_t n)
{
	uint8_t t[16];
	size_t tn = type_of(h, t);

	/* A 16-bit UUID and its 128-bit form over the Bluetooth base are the same UUID; our own
	 * 128-bit ones are not on that base, and clients send 16-bit types as 16-bit. */
	return tn == n && memcmp(t, uuid, n) == 0;
}

static size_t err(struct gatt_server *s, uint8_t *rsp, uint8_t op, uint16_t h, uint8_t code)
{
	rsp[0] = LS_ATT_ERROR_RSP;
	rsp[1] = op;
	wr16(rsp + 2, h);
	rsp[4] = code;
	s->stats.errors++;
	return 5;
}

/* start/end of a range request: §3.4.3.1 etc. start 0 or start > end is Invalid Handle. */
static bool bad_range(uint16_t start, uint16_t end)
{
	return start == 0 || start > end;
}

static size_t find_info(struct gatt_server *s, const uint8_t *p, size_t len, uint8_t *rsp,
			size_t mtu)
{
	if (len != 5) {
		return err(s, rsp, p[0], 0, LS_ATT_E_INVALID_PDU);
	}
	uint16_t start = rd16(p + 1), end = rd16(p + 3);
	size_t n = 2, fmt_len = 0;

	if (bad_range(start, end)) {
		return err(s, rsp, p[0], start, LS_ATT_E_INVALID_HANDLE);
	}
	for (uint32_t h = start; h <= end && h <= GATT_H_LAST; h++) {
		uint8_t t[16];
		size_t tn = type_of((uint16_t)h, t);

		if (fmt_len == 0) {
			fmt_len = tn;
		}
		if (tn != fmt_len || n + 2 + tn > mtu) {
			break;
		}
		wr16(rsp + n, (uint16_t)h);
		memcpy(rsp + n + 2, t, tn);
		n += 2 + tn;
	}
	if (n == 2) {
		return err(s, rsp, p[0], start, LS_ATT_E_NOT_FOUND);
	}
	rsp[0] = LS_ATT_FIND_INFO_RSP;
	rsp[1] = fmt_len == 2 ? 1 : 2; /* §3.4.3.2 format */
	return n;
}

static size_t find_by_type(struct gatt_server *s, const uint8_t *p, size_t len, uint8_t *rsp,
			   size_t mtu)
{
	if (len < 7) {
		return err(s, rsp, p[0], 0, LS_ATT_E_INVALID_PDU);
	}
	uint16_t start = rd16(p + 1), end = rd16(p + 3), type = rd16(p + 5);
	const uint8_t *want = p + 7;
	size_t want_len = len - 7, n = 1;
	uint8_t tmp[19];

	if (bad_range(start, end)) {
		return err(s, rsp, p[0], start, LS_ATT_E_INVALID_HANDLE);
	}
	for (uint32_t h = start; h <= end && h <= GATT_H_LAST; h++) {
		size_t vl;
		const uint8_t *v;

		if (table[h].type128 != NULL || table[h].type16 != type) {
			continue;
		}
		v = value_of(s, (uint16_t)h, &vl, tmp);
		if (vl != want_len || (vl > 0 && memcmp(v, want, vl) != 0)) {
			continue;
		}
		if (n + 4 > mtu) {
			break;
		}
		/* §3.4.3.4: group end of a grouping attribute, else the handle itself. */
		wr16(rsp + n, (uint16_t)h);
		wr16(rsp + n + 2, table[h].group_end ? table[h].group_end : (uint16_t)h);
		n += 4;
	}
	if (n == 1) {
		return err(s, rsp, p[0], start, LS_ATT_E_NOT_FOUND);
	}
	rsp[0] = LS_ATT_FIND_BY_TYPE_RSP;
	return n;
}

static size_t read_by_type(struct gatt_server *s, const uint8_t *p, size_t len, uint8_t *rsp,
			   size_t mtu, bool group)
{
	if (len != 7 && len != 21) {
		return err(s, rsp, p[0], 0, LS_ATT_E_INVALID_PDU);
	}
	uint16_t start = rd16(p + 1), end = rd16(p + 3);
	size_t ulen = len - 5, n = 2, entry = 0;
	uint8_t tmp[19];

	if (bad_range(start, end)) {
		return err(s, rsp, p[0], start, LS_ATT_E_INVALID_HANDLE);
	}
	/* §3.4.4.9: only primary service declarations group (no secondary services here). */
	if (group && !(ulen == 2 && rd16(p + 5) == LS_UUID_PRIMARY_SERVICE)) {
		if (ulen == 2 && rd16(p + 5) == 0x2801) {
			return err(s, rsp, p[0], start, LS_ATT_E_NOT_FOUND);
		}
		return err(s, rsp, p[0], start, LS_ATT_E_UNSUPPORTED_GROUP);
	}
	for (uint32_t h = start; h <= end && h <= GATT_H_LAST; h++) {
		size_t vl, head = group ? 4u : 2u;
		const uint8_t *v;

		if (!type_is((uint16_t)h, p + 5, ulen)) {
			continue;
		}
		if (!(table[h].perm & P_READ)) {
			if (entry == 0) {
				return err(s, rsp, p[0], (uint16_t)h, LS_ATT_E_READ_NOT_PERMITTED);
			}
			break;
		}
		v = value_of(s, (uint16_t)h, &vl, tmp);
		/* §3.4.4.2: values truncated to MTU - 4 (and 253); every entry the same length. */
		size_t max = mtu - 2 - head;

		if (max > 255 - head) {
			max = 255 - head;
		}
		if (vl > max) {
			vl = max;
		}
		if (entry == 0) {
			entry = head + vl;
		} else if (head + vl != entry || n + entry > mtu) {
			break;
		}
		wr16(rsp + n, (uint16_t)h);
		if (group) {
			wr16(rsp + n + 2, table[h].group_end);
		}
		memcpy(rsp + n + head, v, vl);
		n += entry;
	}
	if (entry == 0) {
		return err(s, rsp, p[0], start, LS_ATT_E_NOT_FOUND);
	}
	rsp[0] = group ? LS_ATT_READ_BY_GROUP_RSP : LS_ATT_READ_BY_TYPE_RSP;
	rsp[1] = (uint8_t)entry;
	return n;
}

static size_t read_value(struct gatt_server *s, const uint8_t *p, size_t len, uint8_t *rsp,
			 size_t mtu, bool blob)
{
	if (len != (blob ? 5u : 3u)) {
		return err(s, rsp, p[0], 0, LS_ATT_E_INVALID_PDU);
	}
	uint16_t h = rd16(p + 1), off = blob ? rd16(p + 3) : 0;
	uint8_t tmp[19];
	size_t vl;

	if (h == 0 || h > GATT_H_LAST) {
		return err(s, rsp, p[0], h, LS_ATT_E_INVALID_HANDLE);
	}
	if (!(table[h].perm & P_READ)) {
		return err(s, rsp, p[0], h, LS_ATT_E_READ_NOT_PERMITTED);
	}
	const uint8_t *v = value_of(s, h, &vl, tmp);

	if (off > vl) {
		return err(s, rsp, p[0], h, LS_ATT_E_INVALID_OFFSET);
	}
	vl -= off;
	if (vl > mtu - 1) {
		vl = mtu - 1;
	}
	rsp[0] = blob ? LS_ATT_READ_BLOB_RSP : LS_ATT_READ_RSP;
	if (vl > 0) {
		memcpy(rsp + 1, v + off, vl);
	}
	return 1 + vl;
}

/* 0 or an ATT error code. */
static uint8_t write_value(struct gatt_server *s, uint16_t h, const uint8_t *v, size_t vl)
{
	if (h == 0 || h > GATT_H_LAST) {
		return LS_ATT_E_INVALID_HANDLE;
	}
	if (!(table[h].perm & P_WRITE)) {
		return LS_ATT_E_WRITE_NOT_PERMITTED;
	}
	if (table[h].kind == K_CCCD) {
		if (vl != 2) {
			return LS_ATT_E_INVALID_LENGTH;
		}
		s->notify_on = (v[0] & 1u) != 0;
		return 0;
	}
	/* The config characteristic: one Envelope{beacon_config}. */
	ls_envelope env;

	if (vl > GATT_VALUE_MAX) {
		s->stats.config_refused++;
		return LS_ATT_E_INVALID_LENGTH;
	}
	if (ls_msg_decode(v, vl, &env) != 0 ||
	    env.which_body != lodestone_v1_Envelope_beacon_config_tag) {
		s->stats.config_refused++;
		return LS_ATT_E_CONFIG_REFUSED;
	}
	if (s->on_config != NULL && s->on_config(s->on_config_ctx, &env.body.beacon_config) != 0) {
		s->stats.config_refused++;
		return LS_ATT_E_CONFIG_REFUSED;
	}
	if (gatt_server_set_config(s, &env.body.beacon_config) != 0) {
		s->stats.config_refused++;
		return LS_ATT_E_CONFIG_REFUSED;
	}
	s->stats.config_writes++;
	return 0;
}

size_t gatt_server_handle(struct gatt_server *s, const uint8_t *pdu, size_t len, uint8_t *rsp,
			  size_t cap)
{
	size_t mtu = s->mtu;

	if (len == 0 || cap < LS_ATT_MTU_MAX) {
		return 0;
	}
	s->stats.requests++;
	switch (pdu[0]) {
	case LS_ATT_MTU_REQ: {
		if (len != 3) {
			return err(s, rsp, pdu[0], 0, LS_ATT_E_INVALID_PDU);
		}
		uint16_t client = rd16(pdu + 1);

		/* §3.4.2.2: the MTU is the smaller of the two, never below the default. */
		s->mtu = client < LS_ATT_MTU_DEFAULT ? LS_ATT_MTU_DEFAULT
			 : client > LS_ATT_MTU_MAX   ? LS_ATT_MTU_MAX
						     : client;
		rsp[0] = LS_ATT_MTU_RSP;
		wr16(rsp + 1, LS_ATT_MTU_MAX);
		return 3;
	}
	case LS_ATT_FIND_INFO_REQ:
		return find_info(s, pdu, len, rsp, mtu);
	case LS_ATT_FIND_BY_TYPE_REQ:
		return find_by_type(s, pdu, len, rsp, mtu);
	case LS_ATT_READ_BY_TYPE_REQ:
		return read_by_type(s, pdu, len, rsp, mtu, false);
	case LS_ATT_READ_BY_GROUP_REQ:
		return read_by_type(s, pdu, len, rsp, mtu, true);
	case LS_ATT_READ_REQ:
		return read_value(s, pdu, len, rsp, mtu, false);
	case LS_ATT_READ_BLOB_REQ:
		return read_value(s, pdu, len, rsp, mtu, true);
	case LS_ATT_WRITE_REQ: {
		if (len < 3) {
			return err(s, rsp, pdu[0], 0, LS_ATT_E_INVALID_PDU);
		}
		uint16_t h = rd16(pdu + 1);
		uint8_t e = write_value(s, h, pdu + 3, len - 3);

		if (e != 0) {
			return err(s, rsp, pdu[0], h, e);
		}
		rsp[0] = LS_ATT_WRITE_RSP;
		return 1;
	}
	case LS_ATT_WRITE_CMD:
		if (len >= 3) {
			(void)write_value(s, rd16(pdu + 1), pdu + 3, len - 3);
		}
		return 0;
	case LS_ATT_CONFIRM:
		return 0;
	default:
		/* §3.3: a command (bit 6) that is not understood is ignored; a request gets an
		 * error. Responses and notifications from a client make no sense: ignored. */
		if ((pdu[0] & 0x40u) != 0 || (pdu[0] & 1u) != 0 || pdu[0] == LS_ATT_NOTIFY) {
			return 0;
		}
		return err(s, rsp, pdu[0], 0, LS_ATT_E_REQ_NOT_SUPPORTED);
	}
}

void gatt_server_init(struct gatt_server *s, const char *name)
{
	memset(s, 0, sizeof(*s));
	size_t n = strlen(name);

	if (n > sizeof(s->name) - 1) {
		n = sizeof(s->name) - 1;
	}
	memcpy(s->name, name, n);
	s->name[n] = '\0';
	/* Readable from the start: all-zero counters, an empty configuration. */
	lodestone_v1_LinkStats zero = lodestone_v1_LinkStats_init_zero;
	lodestone_v1_BeaconConfig none = lodestone_v1_BeaconConfig_init_zero;

	if (gatt_server_set_stats(s, &zero) != 0 || gatt_server_set_config(s, &none) != 0) {
		assert(0 && "an empty Envelope fits GATT_VALUE_MAX");
	}
	gatt_server_connect(s);
}

void gatt_server_connect(struct gatt_server *s)
{
	s->mtu = LS_ATT_MTU_DEFAULT;
	s->notify_on = false;
	s->seq = 0;
}

int gatt_server_set_config(struct gatt_server *s, const lodestone_v1_BeaconConfig *c)
{
	ls_envelope env;
	size_t n;

	memset(&env, 0, sizeof(env));
	env.which_body = lodestone_v1_Envelope_beacon_config_tag;
	env.body.beacon_config = *c;
	if (ls_msg_encode(&env, s->config, sizeof(s->config), &n) != 0) {
		return -EMSGSIZE;
	}
	s->config_len = n;
	return 0;
}

int gatt_server_set_stats(struct gatt_server *s, const lodestone_v1_LinkStats *st)
{
	ls_envelope env;
	size_t n;

	memset(&env, 0, sizeof(env));
	env.which_body = lodestone_v1_Envelope_stats_tag;
	env.body.stats = *st;
	if (ls_msg_encode(&env, s->stats_value, sizeof(s->stats_value), &n) != 0) {
		return -EMSGSIZE;
	}
	s->stats_len = n;
	return 0;
}

int gatt_server_notify(struct gatt_server *s, ls_envelope *env, uint8_t *out, size_t cap,
		       size_t *len)
{
	size_t n;
	int ret;

	*len = 0;
	if (!s->notify_on) {
		s->stats.dropped_off++;
		return -ENOTCONN;
	}
	if (cap < 3) {
		return -EINVAL;
	}
	env->seq = s->seq + 1u;
	/* PROTOCOL.md: at most MTU - 3 bytes, never split. */
	size_t room = (size_t)s->mtu - 3u;

	if (room > cap - 3) {
		room = cap - 3;
	}
	ret = ls_msg_encode(env, out + 3, room, &n);
	if (ret == -ENOSPC) {
		s->stats.dropped_mtu++;
		return -EMSGSIZE;
	}
	if (ret != 0) {
		return ret;
	}
	out[0] = LS_ATT_NOTIFY;
	wr16(out + 1, GATT_H_RANGE);
	*len = 3 + n;
	s->seq++;
	s->stats.notified++;
	return 0;
}
