/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file relay_hid.h
 * @brief The tag's USB HID relay: the Pi Zero's USB port in gadget mode is a vendor-defined HID
 *        device (configfs f_hid, hw/usb/lodestone-usb-gadget.sh), and every RangeReport goes
 *        to the host as one 64-byte input report (proto/PROTOCOL.md "USB HID tag").
 *
 * Stream: a hello envelope (seq 1) opens every stream, then one range envelope per report,
 * seq counting up. A stream starts when the relay opens and again whenever the host comes
 * back after being away (the gadget refuses writes with ESHUTDOWN while no host has
 * configured it: cable out, host asleep). The host may also open hidraw mid-stream; it accepts
 * the first envelope it sees whatever its seq.
 *
 * Never blocks: /dev/hidgN is opened O_NONBLOCK and f_hid takes one report per host poll, so
 * reports wait in a fixed ring of RELAY_HID_QUEUE; a report that finds the ring full is
 * dropped and counted (the host sees the gap in seq). A range whose envelope exceeds 63 bytes
 * loses its quality fields first (ls_hid_encode()), and failing that is dropped and counted.
 * A missing device node (gadget not set up yet) is retried every second.
 *
 * Ownership: the struct owns its file descriptor. Event loop only.
 */
#ifndef RELAY_HID_H
#define RELAY_HID_H

#include <poll.h>
#include <stdbool.h>
#include <stdint.h>

#include "log.h"
#include "ls_link.h"
#include "relay.h"

#ifdef __cplusplus
extern "C" {
#endif

#define RELAY_HID_QUEUE    16
#define RELAY_HID_RETRY_US 1000000u

struct relay_hid_stats {
	uint64_t sent;         /**< reports the gadget took */
	uint64_t dropped_full; /**< ring full (host not polling fast enough) */
	uint64_t dropped_size; /**< envelope over 63 bytes even without quality */
	uint64_t stripped;     /**< sent without their quality fields */
	uint64_t host_absent;  /**< reports dropped while no host was there */
	uint64_t streams;      /**< hellos queued: relay opened, host came back */
	uint64_t open_errors;
};

struct relay_hid {
	int fd;
	char path[64];
	uint32_t tag_id;
	uint32_t seq;       /**< last seq queued in this stream */
	bool host_present;  /**< the last write reached a configured host */
	uint64_t retry_us;  /**< when to retry opening the node */
	unsigned head, len; /**< ring of pending reports */
	uint8_t q[RELAY_HID_QUEUE][LS_HID_REPORT_LEN];
	struct relay relay; /**< hand this to the node */
	const struct lg *log;
	struct relay_hid_stats stats;
};

/**
 * @brief Start relaying to @p path (e.g. "/dev/hidg0"). A node that does not exist yet is not
 *        an error: it is retried from relay_hid_service().
 * @retval 0 success
 * @retval -EINVAL path too long or empty
 */
__attribute__((warn_unused_result)) int relay_hid_open(struct relay_hid *r, const char *path,
						       uint32_t tag_id, const struct lg *log);

void relay_hid_close(struct relay_hid *r);

/** @brief Write what the gadget takes now, reopen a missing node when due. Never blocks. */
void relay_hid_service(struct relay_hid *r, uint64_t now_us);

/** @brief The fd to poll (POLLOUT while reports wait); 0 or 1 entries. */
int relay_hid_pollfds(const struct relay_hid *r, struct pollfd *p, int max);

#ifdef __cplusplus
}
#endif
#endif /* RELAY_HID_H */
