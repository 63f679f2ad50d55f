/* SPDX-License-Identifier: BSD-3-Clause */
#define _GNU_SOURCE /* accept4, SOCK_CLOEXEC, getaddrinfo */
#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include "ls_frame.h"
#include "ls_msg.h"
#include "relay_socket.h"

static int relay_publish(void *ctx, const lodestone_v1_RangeReport *rep, uint64_t now_us);

static const struct relay_ops socket_ops = {.publish = relay_publish};

static int listen_unix(struct relay_socket *r, const char *path)
{
	struct sockaddr_un a;
	struct stat st;

	if (strlen(path) >= sizeof(a.sun_path) || path[0] == '\0') {
		return -EINVAL;
	}
	memset(&a, 0, sizeof(a));
	a.sun_family = AF_UNIX;
	memcpy(a.sun_path, path, strlen(path));
	/* Replace a stale socket (never another kind of file). */
	if (lstat(path, &st) == 0) {
		if (!S_ISSOCK(st.st_mode)) {
			return -EEXIST;
		}
		(void)unlink(path);
	}
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);

	if (fd < 0) {
		return -errno;
	}
	if (bind(fd, (struct sockaddr *)&a, sizeof(a)) != 0 || listen(fd, 4) != 0) {
		int e = -errno;

		close(fd);
		return e;
	}
	r->unix_path = true;
	snprintf(r->path, sizeof(r->path), "%s", path);
	r->listen_fd = fd;
	return 0;
}

static int listen_tcp(struct relay_socket *r, const char *hostport)
{
	char host[96];
	const char *colon = strrchr(hostport, ':');
	struct addrinfo hints, *res = NULL, *ai;
	int ret = -EINVAL;

	if (colon == NULL || (size_t)(colon - hostport) >= sizeof(host) || colon[1] == '\0') {
		return -EINVAL;
	}
	memcpy(host, hostport, (size_t)(colon - hostport));
	host[colon - hostport] = '\0';
	memset(&hints, 0, sizeof(hints));
	hints.ai_family = AF_UNSPEC;
	hints.ai_socktype = SOCK_STREAM;
	hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
	if (getaddrinfo(host[0] ? host : NULL, colon + 1, &hints, &res) != 0) {
		return -EINVAL;
	}
	for (ai = res; ai != NULL; ai = ai->ai_next) {
		int one = 1;
		int fd = socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK,
				ai->ai_protocol);

		if (fd < 0) {
			ret = -errno;
			continue;
		}
		(void)setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
		if (bind(fd, ai->ai_addr, ai->ai_addrlen) == 0 && listen(fd, 4) == 0) {
			r->listen_fd = fd;
			ret = 0;
			break;
		}
		ret = -errno;
		close(fd);
	}
	freeaddrinfo(res);
	return ret;
}

int relay_socket_open(struct relay_socket *r, const char *spec, uint32_t tag_id,
		      const struct lg *log)
{
	int ret;

	memset(r, 0, sizeof(*r));
	r->listen_fd = -1;
	for (int i = 0; i < RELAY_MAX_CLIENTS; i++) {
		r->c[i].fd = -1;
	}
	r->tag_id = tag_id;
	r->log = log;
	r->relay.ops = &socket_ops;
	r->relay.ctx = r;
	if (strncmp(spec, "unix:", 5) == 0) {
		ret = listen_unix(r, spec + 5);
	} else if (strncmp(spec, "tcp:", 4) == 0) {
		ret = listen_tcp(r, spec + 4);
	} else {
		ret = -EINVAL;
	}
	if (ret == 0) {
		lg_printf(log, LG_INFO, "relay listening on %s", spec);
	}
	return ret;
}

int relay_socket_port(const struct relay_socket *r)
{
	struct sockaddr_storage a;
	socklen_t n = sizeof(a);

	memset(&a, 0, sizeof(a));
	if (r->unix_path || getsockname(r->listen_fd, (struct sockaddr *)&a, &n) != 0) {
		return 0;
	}
	if (a.ss_family == AF_INET) {
		return ntohs(((struct sockaddr_in *)&a)->sin_port);
	}
	if (a.ss_family == AF_INET6) {
		return ntohs(((struct sockaddr_in6 *)&a)->sin6_port);
	}
	return 0;
}

static void drop_client(struct relay_socket *r, struct relay_client *c)
{
	close(c->fd);
	c->fd = -1;
	c->len = 0;
	r->stats.closed++;
}

/* Queue one envelope for client @p c; false when it does not fit. */
static bool enqueue(struct relay_socket *r, struct relay_client *c, ls_envelope *env)
{
	uint8_t frame[LS_FRAME_MAX_LEN];
	size_t n;

	env->seq = ++c->seq;
	if (ls_msg_frame(env, frame, sizeof(frame), &n) != 0 || n > sizeof(c->q) - c->len) {
		c->seq--;
		r->stats.dropped++;
		return false;
	}
	memcpy(c->q + c->len, frame, n);
	c->len += n;
	r->stats.sent++;
	return true;
}

static void flush(struct relay_socket *r, struct relay_client *c)
{
	while (c->len > 0) {
		ssize_t n = send(c->fd, c->q, c->len, MSG_DONTWAIT | MSG_NOSIGNAL);

		if (n < 0) {
			if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
				return;
			}
			drop_client(r, c);
			return;
		}
		memmove(c->q, c->q + n, c->len - (size_t)n);
		c->len -= (size_t)n;
	}
}

static void greet(struct relay_socket *r, struct relay_client *c, uint64_t now_us)
{
	ls_envelope env;

	relay_make_hello(&env, r->tag_id, now_us);
	(void)enqueue(r, c, &env);
	flush(r, c);
}

void relay_socket_service(struct relay_socket *r, uint64_t now_us)
{
	for (;;) {
		int fd = accept4(r->listen_fd, NULL, NULL, SOCK_CLOEXEC | SOCK_NONBLOCK);
		int slot = -1;

		if (fd < 0) {
			break;
		}
		for (int i = 0; i < RELAY_MAX_CLIENTS; i++) {
			if (r->c[i].fd < 0) {
				slot = i;
				break;
			}
		}
		if (slot < 0) {
			r->stats.refused++;
			close(fd);
			continue;
		}
		r->c[slot].fd = fd;
		r->c[slot].seq = 0;
		r->c[slot].len = 0;
		r->stats.accepted++;
		lg_printf(r->log, LG_INFO, "relay client %d connected", slot);
		greet(r, &r->c[slot], now_us);
	}
	for (int i = 0; i < RELAY_MAX_CLIENTS; i++) {
		struct relay_client *c = &r->c[i];
		uint8_t junk[256];

		if (c->fd < 0) {
			continue;
		}
		for (;;) {
			ssize_t n = recv(c->fd, junk, sizeof(junk), MSG_DONTWAIT);

			if (n > 0) {
				continue;
			}
			if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
				lg_printf(r->log, LG_INFO, "relay client %d gone", i);
				drop_client(r, c);
			}
			break;
		}
		if (c->fd >= 0) {
			flush(r, c);
		}
	}
}

static int relay_publish(void *ctx, const lodestone_v1_RangeReport *rep, uint64_t now_us)
{
	struct relay_socket *r = ctx;

	for (int i = 0; i < RELAY_MAX_CLIENTS; i++) {
		struct relay_client *c = &r->c[i];
		ls_envelope env;

		if (c->fd < 0) {
			continue;
		}
		relay_make_range(&env, rep, now_us);
		(void)enqueue(r, c, &env);
		flush(r, c);
	}
	return 0;
}

int relay_socket_pollfds(const struct relay_socket *r, struct pollfd *p, int max)
{
	int n = 0;

	if (r->listen_fd >= 0 && n < max) {
		p[n++] = (struct pollfd){.fd = r->listen_fd, .events = POLLIN};
	}
	for (int i = 0; i < RELAY_MAX_CLIENTS && n < max; i++) {
		if (r->c[i].fd >= 0) {
			p[n++] = (struct pollfd){
				.fd = r->c[i].fd,
				.events = (short)(POLLIN | (r->c[i].len > 0 ? POLLOUT : 0)),
			};
		}
	}
	return n;
}

void relay_socket_close(struct relay_socket *r)
{
	for (int i = 0; i < RELAY_MAX_CLIENTS; i++) {
		if (r->c[i].fd >= 0) {
			drop_client(r, &r->c[i]);
		}
	}
	if (r->listen_fd >= 0) {
		close(r->listen_fd);
		r->listen_fd = -1;
	}
	if (r->unix_path) {
		(void)unlink(r->path);
		r->unix_path = false;
	}
}
