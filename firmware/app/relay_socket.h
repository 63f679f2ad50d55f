/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file relay_socket.h
 * @brief The tag's socket relay: a UNIX or TCP stream server that sends each RangeReport to
 *        every connected client as one framed Envelope (proto/PROTOCOL.md, "Tag relay socket").
 *
 * On connect a client first receives Envelope{seq 1, hello: protocol_version 1, device_id
 * "tag-<id>", capabilities CAPABILITY_RANGES, software "lodestone-tag/<version>"}, then one
 * Envelope{seq n, sent_us, range} per range, seq counting up per connection. Bytes a client
 * sends are read and ignored. Never blocks: each client has a fixed 8 KiB queue; a report
 * that does not fit is dropped for that client and counted (the client sees the gap in
 * Envelope.seq and in RangeReport.seq).
 *
 * Ownership: struct relay_socket owns its listening socket and client sockets; a UNIX socket
 * path is created on open (an old socket file there is replaced) and removed on close.
 */
#ifndef RELAY_SOCKET_H
#define RELAY_SOCKET_H

#include <poll.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "log.h"
#include "relay.h"

#ifdef __cplusplus
extern "C" {
#endif

#define RELAY_MAX_CLIENTS 4
#define RELAY_QUEUE       8192

struct relay_client {
	int fd;
	uint32_t seq;
	size_t len;
	uint8_t q[RELAY_QUEUE];
};

struct relay_socket_stats {
	uint64_t accepted;
	uint64_t refused; /**< connections beyond RELAY_MAX_CLIENTS */
	uint64_t sent;    /**< envelopes queued */
	uint64_t dropped; /**< envelopes dropped on a full queue */
	uint64_t closed;
};

struct relay_socket {
	int listen_fd;
	bool unix_path;
	char path[108];
	uint32_t tag_id;
	struct relay_client c[RELAY_MAX_CLIENTS];
	struct relay relay; /**< hand this to the node */
	const struct lg *log;
	struct relay_socket_stats stats;
};

/**
 * @brief Listen on @p spec: "unix:/path" or "tcp:HOST:PORT" (HOST may be empty or 0.0.0.0).
 * @retval 0 success
 * @retval -EINVAL bad spec
 * @retval -errno socket/bind/listen failure
 */
__attribute__((warn_unused_result)) int relay_socket_open(struct relay_socket *r, const char *spec,
							  uint32_t tag_id, const struct lg *log);

void relay_socket_close(struct relay_socket *r);

/** @brief The fds to poll(): the listener (POLLIN) and each client (POLLIN, POLLOUT if queued). */
int relay_socket_pollfds(const struct relay_socket *r, struct pollfd *p, int max);

/** @brief Accept, flush queues, read and discard input, drop closed clients. Never blocks. */
void relay_socket_service(struct relay_socket *r, uint64_t now_us);

/** @brief Bound TCP port (tests use port 0), 0 for a UNIX socket. */
int relay_socket_port(const struct relay_socket *r);

#ifdef __cplusplus
}
#endif
#endif /* RELAY_SOCKET_H */
