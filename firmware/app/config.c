/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>
#include <stdio.h>
#include <string.h>

#include "config.h"
#include "log.h"
#include "relay.h"

static uint32_t min_reply_us(const struct dw1000_radio *r, uint32_t host_us);

void node_config_default(struct node_config *c, enum node_role role)
{
	memset(c, 0, sizeof(*c));
	c->role = role;
	dw1000_radio_default(&c->dw.radio);
	c->dw.pan_id = 0xDECA;
	c->dw.tx_antenna_delay = 16436;
	c->dw.rx_antenna_delay = 16436;
	c->dw.spi_slow_hz = 2000000;
	c->dw.spi_fast_hz = 20000000;
	snprintf(c->spi_device, sizeof(c->spi_device), "/dev/spidev0.0");
	snprintf(c->gpio_chip, sizeof(c->gpio_chip), "/dev/gpiochip0");
	c->irq_line = 25;
	c->reset_line = 24;
	c->reply_us = 0; /* from the radio settings, node_reply_us() */
	c->gap_us = 0;
	c->bias_correction = true;
	c->slot_count = 1;
	c->slot_us = 40000;
	c->health_ms = 250;
	snprintf(c->relay, sizeof(c->relay), "none");
	snprintf(c->can_interface, sizeof(c->can_interface), "none");
	c->can_health_ms = 1000;
	c->log_level = LG_INFO;
}

/* ---------------------------------------------------------------------------------------- */
/* Keys                                                                                      */

enum kind {
	K_ROLE,
	K_U8,
	K_U16,
	K_U32,
	K_BOOL,
	K_STR,
	K_LIST,
	K_LOG,
	K_RELAY
};

struct key {
	const char *name;
	enum kind kind;
	size_t off;
	size_t size; /* K_STR: buffer size */
	uint32_t min, max;
};

#define OFF(f) offsetof(struct node_config, f)

static const struct key keys[] = {
	{"role", K_ROLE, OFF(role), 0, 0, 0},
	{"id", K_U16, OFF(id), 0, 1, 0xFFFD},
	{"name", K_STR, OFF(name), sizeof(((struct node_config *)0)->name), 0, 0},
	{"pan_id", K_U16, OFF(dw.pan_id), 0, 0, 0xFFFE},
	{"board.spi_device", K_STR, OFF(spi_device), sizeof(((struct node_config *)0)->spi_device),
	 0, 0},
	{"board.spi_slow_hz", K_U32, OFF(dw.spi_slow_hz), 0, 100000, 3000000},
	{"board.spi_fast_hz", K_U32, OFF(dw.spi_fast_hz), 0, 100000, 20000000},
	{"board.gpio_chip", K_STR, OFF(gpio_chip), sizeof(((struct node_config *)0)->gpio_chip), 0,
	 0},
	{"board.irq_line", K_U32, OFF(irq_line), 0, 0, 511},
	{"board.reset_line", K_U32, OFF(reset_line), 0, 0, 511},
	{"radio.channel", K_U8, OFF(dw.radio.channel), 0, 1, 7},
	{"radio.prf_mhz", K_U8, OFF(dw.radio.prf_mhz), 0, 16, 64},
	{"radio.preamble_length", K_U16, OFF(dw.radio.preamble_len), 0, 64, 4096},
	{"radio.preamble_code", K_U8, OFF(dw.radio.preamble_code), 0, 1, 24},
	{"radio.data_rate_kbps", K_U16, OFF(dw.radio.data_rate_kbps), 0, 110, 6800},
	{"radio.tx_power", K_U32, OFF(dw.radio.tx_power), 0, 0, 0xFFFFFFFFu},
	{"radio.smart_power", K_BOOL, OFF(dw.radio.smart_power), 0, 0, 0},
	{"antenna.tx_delay", K_U16, OFF(dw.tx_antenna_delay), 0, 0, 0xFFFF},
	{"antenna.rx_delay", K_U16, OFF(dw.rx_antenna_delay), 0, 0, 0xFFFF},
	{"twr.reply_us", K_U32, OFF(reply_us), 0, 0, 100000},
	{"twr.gap_us", K_U32, OFF(gap_us), 0, 0, 10000000},
	{"twr.bias_correction", K_BOOL, OFF(bias_correction), 0, 0, 0},
	{"twr.beacons", K_LIST, OFF(beacons), 0, 1, 0xFFFD},
	{"tdma.slot_index", K_U8, OFF(slot_index), 0, 0, 63},
	{"tdma.slot_count", K_U8, OFF(slot_count), 0, 1, 64},
	{"tdma.slot_us", K_U32, OFF(slot_us), 0, 1000, 1000000},
	{"tdma.sync_beacon", K_U16, OFF(sync_beacon), 0, 1, 0xFFFD},
	{"health.interval_ms", K_U32, OFF(health_ms), 0, 10, 60000},
	{"relay", K_RELAY, OFF(relay), sizeof(((struct node_config *)0)->relay), 0, 0},
	{"log.level", K_LOG, OFF(log_level), 0, 0, 0},
	{"can.interface", K_STR, OFF(can_interface),
	 sizeof(((struct node_config *)0)->can_interface), 0, 0},
	{"can.health_ms", K_U32, OFF(can_health_ms), 0, 100, 60000},
};

#define N_KEYS (sizeof(keys) / sizeof(keys[0]))

const char *const *node_config_keys(void)
{
	static const char *names[N_KEYS + 1];

	for (size_t i = 0; i < N_KEYS; i++) {
		names[i] = keys[i].name;
	}
	names[N_KEYS] = NULL;
	return names;
}

/* ---------------------------------------------------------------------------------------- */
/* Errors                                                                                    */

static int fail(struct config_error *e, const char *file, unsigned line, const char *key,
		const char *fmt, const char *arg)
{
	snprintf(e->file, sizeof(e->file), "%s", file != NULL ? file : "(config)");
	e->line = line;
	snprintf(e->key, sizeof(e->key), "%s", key != NULL ? key : "");
	snprintf(e->msg, sizeof(e->msg), fmt, arg != NULL ? arg : "");
	return -EINVAL;
}

int config_error_format(const struct config_error *e, char *buf, size_t cap)
{
	if (e->line != 0 && e->key[0] != '\0') {
		return snprintf(buf, cap, "%s:%u: key '%s': %s", e->file, e->line, e->key, e->msg);
	}
	if (e->line != 0) {
		return snprintf(buf, cap, "%s:%u: %s", e->file, e->line, e->msg);
	}
	if (e->key[0] != '\0') {
		return snprintf(buf, cap, "%s: key '%s': %s", e->file, e->key, e->msg);
	}
	return snprintf(buf, cap, "%s: %s", e->file, e->msg);
}

/* ---------------------------------------------------------------------------------------- */
/* Values                                                                                    */

/* Decimal or 0x hex, no sign, no spaces, no overflow. Locale-free. */
static int parse_u32(const char *s, uint32_t *out)
{
	uint64_t v = 0;
	unsigned base = 10;

	if (s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
		base = 16;
		s += 2;
	}
	if (*s == '\0') {
		return -EINVAL;
	}
	for (; *s != '\0'; s++) {
		unsigned d;

		if (*s >= '0' && *s <= '9') {
			d = (unsigned)(*s - '0');
		} else if (base == 16 && *s >= 'a' && *s <= 'f') {
			d = (unsigned)(*s - 'a' + 10);
		} else if (base == 16 && *s >= 'A' && *s <= 'F') {
			d = (unsigned)(*s - 'A' + 10);
		} else {
			return -EINVAL;
		}
		if (d >= base) {
			return -EINVAL;
		}
		v = v * base + d;
		if (v > 0xFFFFFFFFu) {
			return -ERANGE;
		}
	}
	*out = (uint32_t)v;
	return 0;
}

static int parse_bool(const char *s, bool *out)
{
	if (strcmp(s, "true") == 0 || strcmp(s, "yes") == 0 || strcmp(s, "1") == 0) {
		*out = true;
		return 0;
	}
	if (strcmp(s, "false") == 0 || strcmp(s, "no") == 0 || strcmp(s, "0") == 0) {
		*out = false;
		return 0;
	}
	return -EINVAL;
}

static int set_value(struct node_config *c, const struct key *k, const char *v, const char *file,
		     unsigned line, struct config_error *e)
{
	uint8_t *p = (uint8_t *)c + k->off;
	uint32_t u;
	int ret;

	switch (k->kind) {
	case K_ROLE:
		if (strcmp(v, "beacon") == 0) {
			c->role = NODE_BEACON;
		} else if (strcmp(v, "tag") == 0) {
			c->role = NODE_TAG;
		} else {
			return fail(e, file, line, k->name, "'%s' is not 'beacon' or 'tag'", v);
		}
		return 0;
	case K_U8:
	case K_U16:
	case K_U32:
		ret = parse_u32(v, &u);
		if (ret != 0) {
			return fail(e, file, line, k->name,
				    "'%s' is not a number (decimal or 0x hex)", v);
		}
		if (u < k->min || u > k->max) {
			char range[48];

			snprintf(range, sizeof(range), "%s not in %u .. %u", v, k->min, k->max);
			return fail(e, file, line, k->name, "%s", range);
		}
		if (k->kind == K_U8) {
			*p = (uint8_t)u;
		} else if (k->kind == K_U16) {
			uint16_t w = (uint16_t)u;

			memcpy(p, &w, sizeof(w));
		} else {
			memcpy(p, &u, sizeof(u));
		}
		return 0;
	case K_BOOL: {
		bool b;

		if (parse_bool(v, &b) != 0) {
			return fail(e, file, line, k->name, "'%s' is not true/false/yes/no/1/0", v);
		}
		memcpy(p, &b, sizeof(b));
		return 0;
	}
	case K_STR:
	case K_RELAY:
		if (strlen(v) >= k->size) {
			return fail(e, file, line, k->name, "value too long%s", "");
		}
		if (k->kind == K_RELAY && relay_kind_of(v) < 0) {
			if (strcmp(v, "unix:") == 0) {
				return fail(e, file, line, k->name, "empty UNIX socket path%s", "");
			}
			return fail(e, file, line, k->name,
				    "'%s' is not 'none', 'unix:PATH', 'tcp:HOST:PORT', "
				    "'hid:/dev/hidgN' or 'ble:hciN'",
				    v);
		}
		memcpy(p, v, strlen(v) + 1);
		return 0;
	case K_LOG: {
		int lv = lg_level_parse(v);

		if (lv < 0) {
			return fail(e, file, line, k->name, "'%s' is not err, warn, info or debug",
				    v);
		}
		c->log_level = lv;
		return 0;
	}
	case K_LIST: {
		char item[16];
		const char *s = v;

		c->n_beacons = 0;
		while (*s != '\0') {
			size_t n = 0;

			while (*s == ' ' || *s == '\t') {
				s++;
			}
			while (s[n] != '\0' && s[n] != ',' && s[n] != ' ' && s[n] != '\t') {
				n++;
			}
			if (n == 0 || n >= sizeof(item)) {
				return fail(e, file, line, k->name,
					    "bad list '%s' (ids, comma separated)", v);
			}
			memcpy(item, s, n);
			item[n] = '\0';
			s += n;
			while (*s == ' ' || *s == '\t') {
				s++;
			}
			if (*s == ',') {
				s++;
				if (*s == '\0') {
					return fail(e, file, line, k->name,
						    "trailing comma in '%s'", v);
				}
			} else if (*s != '\0') {
				return fail(e, file, line, k->name,
					    "bad list '%s' (ids, comma separated)", v);
			}
			if (parse_u32(item, &u) != 0 || u < k->min || u > k->max) {
				return fail(e, file, line, k->name,
					    "'%s' is not a beacon id (1 .. 65533)", item);
			}
			if (c->n_beacons >= TWR_MAX_BEACONS) {
				return fail(e, file, line, k->name, "more than 16 beacons%s", "");
			}
			for (unsigned i = 0; i < c->n_beacons; i++) {
				if (c->beacons[i] == u) {
					return fail(e, file, line, k->name,
						    "beacon %s listed twice", item);
				}
			}
			c->beacons[c->n_beacons++] = (uint16_t)u;
		}
		if (c->n_beacons == 0) {
			return fail(e, file, line, k->name, "empty list%s", "");
		}
		return 0;
	}
	}
	return fail(e, file, line, k->name, "internal: unknown kind%s", "");
}

/* ---------------------------------------------------------------------------------------- */
/* Lines                                                                                     */

static bool key_char(char ch)
{
	return (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_' || ch == '.';
}

static void trim(char **s, size_t *n)
{
	while (*n > 0 && (**s == ' ' || **s == '\t')) {
		(*s)++;
		(*n)--;
	}
	while (*n > 0 && ((*s)[*n - 1] == ' ' || (*s)[*n - 1] == '\t' || (*s)[*n - 1] == '\r')) {
		(*n)--;
	}
}

int node_config_check(const struct node_config *c, struct config_error *e)
{
	const char *why = NULL;

	if (c->role != NODE_BEACON && c->role != NODE_TAG) {
		return fail(e, NULL, 0, "role", "missing (beacon or tag)%s", "");
	}
	if (c->id == 0) {
		return fail(e, NULL, 0, "id", "missing%s", "");
	}
	if (dw1000_radio_check(&c->dw.radio, &why) != 0) {
		return fail(e, NULL, 0, "radio", "%s", why);
	}
	if (c->reply_us != 0 && c->reply_us < min_reply_us(&c->dw.radio, 100)) {
		char m[64];

		snprintf(m, sizeof(m), "%u us is shorter than these radio settings allow (%u us)",
			 c->reply_us, min_reply_us(&c->dw.radio, 100));
		return fail(e, NULL, 0, "twr.reply_us", "%s", m);
	}
	if (c->role == NODE_TAG) {
		if (c->n_beacons == 0) {
			return fail(e, NULL, 0, "twr.beacons", "a tag needs at least one beacon%s",
				    "");
		}
		if (c->slot_index >= c->slot_count) {
			return fail(e, NULL, 0, "tdma.slot_index",
				    "must be below tdma.slot_count%s", "");
		}
		struct twr_config t;
		struct twr probe;
		bool listed = c->sync_beacon == 0;

		for (unsigned i = 0; i < c->n_beacons; i++) {
			listed = listed || c->beacons[i] == c->sync_beacon;
		}
		if (!listed) {
			return fail(e, NULL, 0, "tdma.sync_beacon", "not one of twr.beacons%s", "");
		}
		node_twr_config(c, &t);
		if (twr_init(&probe, &t) != 0) {
			return fail(e, NULL, 0, "tdma.slot_us",
				    "slot shorter than one exchange at these radio settings%s", "");
		}
	}
	return 0;
}

/* A refusal naming the key; the message is formatted first (fail() takes one string). */
#define REFUSE(key, ...) (snprintf(m_, sizeof(m_), __VA_ARGS__), fail(e, NULL, 0, (key), "%s", m_))

int node_config_apply_remote(const struct node_config *now, const lodestone_v1_BeaconConfig *in,
			     struct node_config *out, struct config_error *e)
{
	struct node_config c = *now;
	char m_[96];

	memset(e, 0, sizeof(*e));
	if (in->id != 0 && in->id != now->id) {
		return REFUSE("id", "%u is not this device's id", (unsigned)in->id);
	}
	if (in->channel != 0) {
		if (in->channel > 7) {
			return REFUSE("radio.channel", "%u not in 1 .. 7", (unsigned)in->channel);
		}
		c.dw.radio.channel = (uint8_t)in->channel;
	}
	if (in->tx_antenna_delay != 0) {
		if (in->tx_antenna_delay > 0xFFFF) {
			return REFUSE("antenna.tx_delay", "%u not in 0 .. 65535",
				      (unsigned)in->tx_antenna_delay);
		}
		c.dw.tx_antenna_delay = (uint16_t)in->tx_antenna_delay;
	}
	if (in->rx_antenna_delay != 0) {
		if (in->rx_antenna_delay > 0xFFFF) {
			return REFUSE("antenna.rx_delay", "%u not in 0 .. 65535",
				      (unsigned)in->rx_antenna_delay);
		}
		c.dw.rx_antenna_delay = (uint16_t)in->rx_antenna_delay;
	}
	if (in->tdma_slot_count != 0) {
		if (in->tdma_slot_count > 64 || in->tdma_slot >= in->tdma_slot_count) {
			return REFUSE("tdma.slot_index", "%u of %u slots", (unsigned)in->tdma_slot,
				      (unsigned)in->tdma_slot_count);
		}
		c.slot_count = (uint8_t)in->tdma_slot_count;
		c.slot_index = (uint8_t)in->tdma_slot;
	}
	if (in->tdma_slot_us != 0) {
		if (in->tdma_slot_us < 1000 || in->tdma_slot_us > 1000000) {
			return REFUSE("tdma.slot_us", "%u not in 1000 .. 1000000",
				      (unsigned)in->tdma_slot_us);
		}
		c.slot_us = in->tdma_slot_us;
	}
	c.config_version = in->config_version;
	if (node_config_check(&c, e) != 0) {
		return -EINVAL;
	}
	*out = c;
	return 0;
}

void node_config_to_remote(const struct node_config *c, lodestone_v1_BeaconConfig *out)
{
	memset(out, 0, sizeof(*out));
	out->id = c->id;
	out->tx_antenna_delay = c->dw.tx_antenna_delay;
	out->rx_antenna_delay = c->dw.rx_antenna_delay;
	out->tdma_slot = c->slot_index;
	out->tdma_slot_count = c->slot_count;
	out->tdma_slot_us = c->slot_us;
	out->channel = c->dw.radio.channel;
	out->config_version = c->config_version;
}

int node_config_parse(const char *text, size_t len, const char *file, struct node_config *out,
		      struct config_error *e)
{
	struct node_config c;
	char section[32] = "";
	bool seen[N_KEYS] = {false};
	unsigned line = 0;
	size_t pos = 0;
	int ret = 0;

	memset(e, 0, sizeof(*e));
	node_config_default(&c, (enum node_role)0);
	c.log_level = LG_INFO;
	if (len > CONFIG_MAX_TEXT) {
		ret = fail(e, file, 0, NULL, "file larger than 64 KiB%s", "");
		goto out;
	}
	while (pos < len) {
		char buf[CONFIG_MAX_LINE + 1];
		size_t n = 0;

		line++;
		while (pos < len && text[pos] != '\n') {
			if (text[pos] == '\0') {
				ret = fail(e, file, line, NULL, "NUL byte in the file%s", "");
				goto out;
			}
			if (n == CONFIG_MAX_LINE) {
				ret = fail(e, file, line, NULL, "line longer than 256 bytes%s", "");
				goto out;
			}
			buf[n++] = text[pos++];
		}
		pos++; /* the newline */
		buf[n] = '\0';
		char *hash = memchr(buf, '#', n);

		if (hash != NULL) {
			n = (size_t)(hash - buf);
		}
		char *s = buf;

		trim(&s, &n);
		s[n] = '\0';
		if (n == 0) {
			continue;
		}
		if (s[0] == '[') {
			if (s[n - 1] != ']' || n < 3 || n - 2 >= sizeof(section)) {
				ret = fail(e, file, line, NULL, "bad section header '%s'", s);
				goto out;
			}
			for (size_t i = 1; i + 1 < n; i++) {
				if (!key_char(s[i]) || s[i] == '.') {
					ret = fail(e, file, line, NULL, "bad section name '%s'", s);
					goto out;
				}
			}
			memcpy(section, s + 1, n - 2);
			section[n - 2] = '\0';
			continue;
		}
		char *eq = strchr(s, '=');

		if (eq == NULL) {
			ret = fail(e, file, line, NULL, "'%s' is not 'key = value'", s);
			goto out;
		}
		char *k = s, *v = eq + 1;
		size_t kn = (size_t)(eq - s), vn = n - kn - 1;

		trim(&k, &kn);
		trim(&v, &vn);
		k[kn] = '\0';
		v[vn] = '\0';
		char full[64];

		if (kn == 0) {
			ret = fail(e, file, line, NULL, "missing key before '='%s", "");
			goto out;
		}
		for (size_t i = 0; i < kn; i++) {
			if (!key_char(k[i])) {
				ret = fail(e, file, line, k, "bad character in key%s", "");
				goto out;
			}
		}
		if (snprintf(full, sizeof(full), "%s%s%s", section, section[0] ? "." : "", k) >=
		    (int)sizeof(full)) {
			ret = fail(e, file, line, k, "key too long%s", "");
			goto out;
		}
		size_t ki = 0;

		while (ki < N_KEYS && strcmp(keys[ki].name, full) != 0) {
			ki++;
		}
		if (ki == N_KEYS) {
			ret = fail(e, file, line, full, "unknown key%s", "");
			goto out;
		}
		if (seen[ki]) {
			ret = fail(e, file, line, full, "given twice%s", "");
			goto out;
		}
		seen[ki] = true;
		if (vn == 0) {
			ret = fail(e, file, line, full, "missing value%s", "");
			goto out;
		}
		if ((ret = set_value(&c, &keys[ki], v, file, line, e)) != 0) {
			goto out;
		}
	}
	if ((ret = node_config_check(&c, e)) != 0) {
		snprintf(e->file, sizeof(e->file), "%s", file != NULL ? file : "(config)");
		goto out;
	}
	c.dw.short_addr = c.id;
	if (c.name[0] == '\0') {
		snprintf(c.name, sizeof(c.name), "%s-%u", c.role == NODE_TAG ? "tag" : "beacon",
			 c.id);
	}
	*out = c;
	return 0;
out:
	node_config_default(out, NODE_TAG);
	return ret;
}

/* ---------------------------------------------------------------------------------------- */
/* Derived ranging timing                                                                    */

static uint32_t ps_to_us(int64_t ps)
{
	return (uint32_t)((ps + 999999) / 1000000);
}

/* The shortest reply the radio settings allow: the rest of the frame just received (PHR and
 * data after its RMARKER), then the host's work, then the reply's own preamble and SFD before
 * its RMARKER. */
static uint32_t min_reply_us(const struct dw1000_radio *r, uint32_t host_us)
{
	struct dw1000_frame_timing resp;

	dw1000_frame_timing(r, twr_frame_len(TWR_MSG_RESPONSE) + 2, &resp);
	return ps_to_us(resp.phr_ps + resp.data_ps) + host_us + ps_to_us(resp.shr_ps);
}

uint32_t node_reply_us(const struct node_config *c)
{
	if (c->reply_us != 0) {
		return c->reply_us;
	}
	/* 350 us of host work: a Pi Zero's GPIO-to-user-space latency plus ~15 SPI
	 * transactions at 20 MHz. Rounded up to 50 us. */
	uint32_t us = min_reply_us(&c->dw.radio, 350);

	return (us + 49) / 50 * 50;
}

void node_twr_config(const struct node_config *c, struct twr_config *t)
{
	struct dw1000_frame_timing poll, resp, fin, rep;
	const struct dw1000_radio *r = &c->dw.radio;

	/* Frame lengths with the 2-octet FCS (firmware/twr/twr_frame.h). */
	dw1000_frame_timing(r, twr_frame_len(TWR_MSG_POLL) + 2, &poll);
	dw1000_frame_timing(r, twr_frame_len(TWR_MSG_RESPONSE) + 2, &resp);
	dw1000_frame_timing(r, twr_frame_len(TWR_MSG_FINAL) + 2, &fin);
	dw1000_frame_timing(r, twr_frame_len(TWR_MSG_REPORT) + 2, &rep);
	const uint32_t tail_poll = ps_to_us(poll.phr_ps + poll.data_ps);
	const uint32_t tail_resp = ps_to_us(resp.phr_ps + resp.data_ps);
	const uint32_t tail_fin = ps_to_us(fin.phr_ps + fin.data_ps);
	const uint32_t tail_rep = ps_to_us(rep.phr_ps + rep.data_ps);
	const uint32_t margin = 100;

	memset(t, 0, sizeof(*t));
	t->role = c->role == NODE_TAG ? TWR_ROLE_TAG : TWR_ROLE_BEACON;
	t->pan_id = c->dw.pan_id;
	t->addr = c->id;
	t->tx_antenna_delay = c->dw.tx_antenna_delay;
	const uint32_t reply = node_reply_us(c);

	t->reply_us = reply;
	/* Receiver on from the end of our frame to the end of the answer, RMARKER to RMARKER
	 * being reply_us. */
	t->resp_timeout_us = reply + tail_resp - tail_poll + margin;
	t->final_timeout_us = reply + tail_fin - tail_resp + margin;
	/* The REPORT goes out as soon as the beacon has handled the FINAL: allow reply_us for
	 * that, then its preamble and body. */
	t->report_timeout_us = reply + ps_to_us(rep.shr_ps) + tail_rep + margin;
	t->shr_us = ps_to_us(poll.shr_ps);
	t->frame_us = ps_to_us(rep.total_ps);
	t->exchange_us = t->shr_us + 2 * reply + tail_fin + t->report_timeout_us + 400;
	t->gap_us = c->gap_us;
	t->backstop_us = 2000;
	t->channel = r->channel;
	t->prf_mhz = r->prf_mhz;
	t->bias_correction = c->bias_correction;
	memcpy(t->beacons, c->beacons, sizeof(t->beacons));
	t->n_beacons = c->n_beacons;
	t->slot_index = c->slot_index;
	t->slot_count = c->slot_count;
	t->slot_us = c->slot_us;
	t->sync_beacon = c->sync_beacon;
}
