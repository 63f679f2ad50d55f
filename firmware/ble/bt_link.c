/* SPDX-License-Identifier: BSD-3-Clause */
#define _GNU_SOURCE /* SOCK_CLOEXEC */
#include "bt_link.h"

#include <errno.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "ls_link.h"

#define MGMT_HDR 6u

static int64_t mono_ms(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

static void put16(uint8_t *p, uint16_t v)
{
	p[0] = (uint8_t)(v & 0xFFu);
	p[1] = (uint8_t)(v >> 8);
}

static uint16_t get16(const uint8_t *p)
{
	return (uint16_t)(p[0] | (p[1] << 8));
}

/* Send one command and wait for its Command Complete / Status; other events are skipped.
 * @p rsp gets the return parameters (after opcode and status). */
static int mgmt_cmd(struct bt_mgmt *m, uint16_t op, const void *param, size_t len, void *rsp,
		    size_t rsp_cap, int timeout_ms)
{
	uint8_t buf[512];
	int64_t end = mono_ms() + timeout_ms;

	if (len > sizeof(buf) - MGMT_HDR) {
		return -EINVAL;
	}
	put16(buf, op);
	put16(buf + 2, m->index);
	put16(buf + 4, (uint16_t)len);
	if (len > 0) {
		memcpy(buf + MGMT_HDR, param, len);
	}
	if (write(m->fd, buf, MGMT_HDR + len) != (ssize_t)(MGMT_HDR + len)) {
		return -errno;
	}
	for (;;) {
		int64_t left = end - mono_ms();
		struct pollfd p = {.fd = m->fd, .events = POLLIN};

		if (left <= 0) {
			return -ETIMEDOUT;
		}
		int r = poll(&p, 1, (int)left);

		if (r < 0 && errno != EINTR) {
			return -errno;
		}
		if (r <= 0) {
			continue;
		}
		ssize_t n = read(m->fd, buf, sizeof(buf));

		if (n < 0) {
			if (errno == EAGAIN || errno == EINTR) {
				continue;
			}
			return -errno;
		}
		if (n < (ssize_t)(MGMT_HDR + 3)) {
			continue;
		}
		uint16_t ev = get16(buf), idx = get16(buf + 2);

		if ((ev != BT_MGMT_EV_CMD_COMPLETE && ev != BT_MGMT_EV_CMD_STATUS) ||
		    idx != m->index || get16(buf + MGMT_HDR) != op) {
			continue;
		}
		uint8_t status = buf[MGMT_HDR + 2];

		if (status == 0x11) { /* Invalid Index */
			return -ENODEV;
		}
		if (status != 0) {
			return -EIO;
		}
		if (rsp != NULL) {
			size_t have = (size_t)n - MGMT_HDR - 3;

			memset(rsp, 0, rsp_cap);
			memcpy(rsp, buf + MGMT_HDR + 3, have < rsp_cap ? have : rsp_cap);
		}
		return 0;
	}
}

int bt_mgmt_open(struct bt_mgmt *m, uint16_t index, int timeout_ms)
{
	struct bt_sockaddr_hci a;
	uint8_t info[32];
	int ret;

	memset(m, 0, sizeof(*m));
	m->index = index;
	m->fd = socket(AF_BLUETOOTH, SOCK_RAW | SOCK_CLOEXEC | SOCK_NONBLOCK, BT_PROTO_HCI);
	if (m->fd < 0) {
		return -errno;
	}
	memset(&a, 0, sizeof(a));
	a.hci_family = AF_BLUETOOTH;
	a.hci_dev = BT_HCI_DEV_NONE;
	a.hci_channel = BT_HCI_CHANNEL_CTRL;
	if (bind(m->fd, (struct sockaddr *)&a, sizeof(a)) != 0) {
		ret = -errno;
		goto fail;
	}
	/* Read Controller Information: address first (mgmt-api.txt). */
	ret = mgmt_cmd(m, BT_MGMT_OP_READ_INFO, NULL, 0, info, sizeof(info), timeout_ms);
	if (ret != 0) {
		goto fail;
	}
	memcpy(m->addr, info, 6);
	return 0;
fail:
	close(m->fd);
	m->fd = -1;
	return ret;
}

int bt_mgmt_power(struct bt_mgmt *m, bool on, int timeout_ms)
{
	uint8_t mode = on ? 1 : 0;

	if (on) {
		/* An LE-only controller has LE on already and may refuse the command. */
		(void)mgmt_cmd(m, BT_MGMT_OP_SET_LE, &mode, 1, NULL, 0, timeout_ms);
	}
	return mgmt_cmd(m, BT_MGMT_OP_SET_POWERED, &mode, 1, NULL, 0, timeout_ms);
}

int bt_mgmt_advertise(struct bt_mgmt *m, const uint8_t *adv, size_t adv_len, const uint8_t *scan,
		      size_t scan_len, int timeout_ms)
{
	uint8_t p[11 + 62];
	uint8_t instance = 1;

	if (adv_len > 31 || scan_len > 31) {
		return -EINVAL;
	}
	/* Replace an instance left by an earlier run. */
	(void)mgmt_cmd(m, BT_MGMT_OP_REMOVE_ADVERTISING, &instance, 1, NULL, 0, timeout_ms);
	memset(p, 0, sizeof(p));
	p[0] = instance;
	uint32_t flags = BT_MGMT_ADV_CONNECTABLE | BT_MGMT_ADV_DISCOV;

	p[1] = (uint8_t)flags;
	p[2] = (uint8_t)(flags >> 8);
	p[3] = (uint8_t)(flags >> 16);
	p[4] = (uint8_t)(flags >> 24);
	/* duration 0, timeout 0: for ever */
	p[9] = (uint8_t)adv_len;
	p[10] = (uint8_t)scan_len;
	if (adv_len > 0) {
		memcpy(p + 11, adv, adv_len);
	}
	if (scan_len > 0) {
		memcpy(p + 11 + adv_len, scan, scan_len);
	}
	return mgmt_cmd(m, BT_MGMT_OP_ADD_ADVERTISING, p, 11 + adv_len + scan_len, NULL, 0,
			timeout_ms);
}

void bt_mgmt_close(struct bt_mgmt *m)
{
	if (m->fd >= 0) {
		close(m->fd);
		m->fd = -1;
	}
}

static int hex_digit(char c)
{
	if (c >= '0' && c <= '9') {
		return c - '0';
	}
	if (c >= 'a' && c <= 'f') {
		return c - 'a' + 10;
	}
	if (c >= 'A' && c <= 'F') {
		return c - 'A' + 10;
	}
	return -1;
}

int bt_addr_parse(const char *s, uint8_t out[6])
{
	uint8_t v[6];

	/* exactly "XX:XX:XX:XX:XX:XX", most significant byte first */
	if (strlen(s) != 17) {
		return -EINVAL;
	}
	for (size_t i = 0; i < 6; i++) {
		const char *p = s + 3 * i;
		const int hi = hex_digit(p[0]), lo = hex_digit(p[1]);

		if (hi < 0 || lo < 0 || (i < 5 && p[2] != ':')) {
			return -EINVAL;
		}
		v[i] = (uint8_t)(hi * 16 + lo);
	}
	for (size_t i = 0; i < 6; i++) {
		out[5 - i] = v[i];
	}
	return 0;
}

void bt_addr_format(const uint8_t a[6], char out[18])
{
	snprintf(out, 18, "%02X:%02X:%02X:%02X:%02X:%02X", a[5], a[4], a[3], a[2], a[1], a[0]);
}

int bt_index_parse(const char *s)
{
	char *end;

	if (strncmp(s, "hci", 3) == 0) {
		s += 3;
	}
	if (*s < '0' || *s > '9') {
		return -EINVAL;
	}
	long v = strtol(s, &end, 10);

	if (*end != '\0' || v < 0 || v > 1000) {
		return -EINVAL;
	}
	return (int)v;
}

static int att_socket(const uint8_t addr[6])
{
	struct bt_sockaddr_l2 a;
	int fd =
		socket(AF_BLUETOOTH, SOCK_SEQPACKET | SOCK_CLOEXEC | SOCK_NONBLOCK, BT_PROTO_L2CAP);

	if (fd < 0) {
		return -errno;
	}
	memset(&a, 0, sizeof(a));
	a.l2_family = AF_BLUETOOTH;
	memcpy(a.l2_bdaddr, addr, 6);
	a.l2_cid = LS_ATT_CID; /* little-endian hosts only: htobs() is the identity here */
	a.l2_bdaddr_type = BT_ADDR_LE_PUBLIC;
	if (bind(fd, (struct sockaddr *)&a, sizeof(a)) != 0) {
		int e = -errno;

		close(fd);
		return e;
	}
	/* No pairing: ranges are not secret, and the link must come up without a user. */
	uint8_t sec[2] = {BT_SECURITY_LOW, 0};

	(void)setsockopt(fd, BT_SOL_BLUETOOTH, BT_SOCKOPT_SECURITY, sec, sizeof(sec));
	return fd;
}

int bt_att_listen(const uint8_t addr[6])
{
	int fd = att_socket(addr);

	if (fd < 0) {
		return fd;
	}
	if (listen(fd, 2) != 0) {
		int e = -errno;

		close(fd);
		return e;
	}
	return fd;
}

int bt_att_connect(const uint8_t local[6], const uint8_t peer[6], uint8_t peer_type)
{
	struct bt_sockaddr_l2 a;
	int fd = att_socket(local);

	if (fd < 0) {
		return fd;
	}
	memset(&a, 0, sizeof(a));
	a.l2_family = AF_BLUETOOTH;
	memcpy(a.l2_bdaddr, peer, 6);
	a.l2_cid = LS_ATT_CID;
	a.l2_bdaddr_type = peer_type;
	if (connect(fd, (struct sockaddr *)&a, sizeof(a)) != 0 && errno != EINPROGRESS) {
		int e = -errno;

		close(fd);
		return e;
	}
	return fd;
}

int bt_att_connect_result(int fd)
{
	int e = 0;
	socklen_t n = sizeof(e);
	struct pollfd p = {.fd = fd, .events = POLLOUT};

	if (poll(&p, 1, 0) == 0) {
		return -EINPROGRESS;
	}
	if (getsockopt(fd, SOL_SOCKET, SO_ERROR, &e, &n) != 0) {
		return -errno;
	}
	return -e;
}
