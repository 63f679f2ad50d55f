/* SPDX-License-Identifier: BSD-3-Clause */
#define _GNU_SOURCE
#include "lodestone_client.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <openssl/err.h>
#include <openssl/ssl.h>
#include <openssl/x509v3.h>

#include "ls_frame.h"
#include "ls_msg.h"

#define EVENTS_CAP 4096u /* decoded events waiting for the app; then reading pauses */

struct lsc_client {
	int fd;
	SSL_CTX *ctx;
	SSL *ssl;
	int tls_want_write;
	int closed;
	char session_id[33];
	uint32_t map_version;
	uint32_t out_seq;
	uint8_t *out;
	size_t out_len, out_off, out_cap, max_pending;
	struct ls_frame_decoder dec;
	uint32_t last_seq;
	uint64_t seen; /* bit k: seq last_seq - k received */
	struct lsc_link_stats stats;
	struct lsc_event *events;
	size_t ev_head, ev_len;
	ls_envelope env; /* scratch, large: kept out of the stack */
};

static void set_err(char *err, size_t len, const char *fmt, const char *a)
{
	if (err && len) {
		snprintf(err, len, fmt, a ? a : "");
	}
}

static int64_t now_ms(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

static void copy_str(char *dst, size_t cap, const char *src)
{
	size_t n = src ? strlen(src) : 0;

	if (n >= cap) {
		n = cap - 1;
	}
	if (n) {
		memcpy(dst, src, n);
	}
	dst[n] = '\0';
}

/* ---- output -------------------------------------------------------------------------------- */

static int queue_bytes(lsc_client *c, const uint8_t *p, size_t n)
{
	if (c->closed) {
		return -EPIPE;
	}
	if (c->out_len - c->out_off + n > c->max_pending) {
		return -ENOBUFS;
	}
	if (c->out_off > 0 && c->out_off == c->out_len) {
		c->out_off = c->out_len = 0;
	}
	if (c->out_len + n > c->out_cap) {
		if (c->out_off > 0) {
			memmove(c->out, c->out + c->out_off, c->out_len - c->out_off);
			c->out_len -= c->out_off;
			c->out_off = 0;
		}
		if (c->out_len + n > c->out_cap) {
			size_t cap = c->out_cap ? c->out_cap : 4096;
			uint8_t *b;

			while (cap < c->out_len + n) {
				cap *= 2;
			}
			b = realloc(c->out, cap);
			if (!b) {
				return -ENOMEM;
			}
			c->out = b;
			c->out_cap = cap;
		}
	}
	memcpy(c->out + c->out_len, p, n);
	c->out_len += n;
	return 0;
}

static int queue_env(lsc_client *c, ls_envelope *e, uint32_t *seq)
{
	uint8_t buf[LS_FRAME_MAX_LEN];
	size_t n = 0;
	int rc;

	e->seq = c->out_seq + 1;
	rc = ls_msg_frame(e, buf, sizeof(buf), &n);
	if (rc < 0) {
		return rc;
	}
	rc = queue_bytes(c, buf, n);
	if (rc < 0) {
		return rc;
	}
	c->out_seq++;
	if (seq) {
		*seq = c->out_seq;
	}
	return 0;
}

static ssize_t raw_write(lsc_client *c, const uint8_t *p, size_t n)
{
	if (c->ssl) {
		int w = SSL_write(c->ssl, p, n > INT32_MAX ? INT32_MAX : (int)n);

		if (w > 0) {
			c->tls_want_write = 0;
			return w;
		}
		switch (SSL_get_error(c->ssl, w)) {
		case SSL_ERROR_WANT_WRITE:
			c->tls_want_write = 1;
			return -EAGAIN;
		case SSL_ERROR_WANT_READ:
			return -EAGAIN;
		default:
			ERR_clear_error();
			return -EPIPE;
		}
	}
	ssize_t w = send(c->fd, p, n, MSG_NOSIGNAL);

	return w < 0 ? -errno : w;
}

int lsc_flush(lsc_client *c)
{
	while (!c->closed && c->out_off < c->out_len) {
		ssize_t w = raw_write(c, c->out + c->out_off, c->out_len - c->out_off);

		if (w > 0) {
			c->out_off += (size_t)w;
			continue;
		}
		if (w == -EINTR) {
			continue;
		}
		if (w == -EAGAIN || w == -EWOULDBLOCK) {
			return 1;
		}
		c->closed = 1;
		return -EPIPE;
	}
	if (c->closed) {
		return -EPIPE;
	}
	c->out_off = c->out_len = 0;
	return 0;
}

size_t lsc_pending(const lsc_client *c)
{
	return c->out_len - c->out_off;
}

int lsc_want_write(const lsc_client *c)
{
	return c->out_off < c->out_len || c->tls_want_write;
}

/* ---- input --------------------------------------------------------------------------------- */

static void put_vec(float d[3], const lodestone_v1_Vec3 *v)
{
	d[0] = v->x;
	d[1] = v->y;
	d[2] = v->z;
}

static void anchor_from(struct lsc_anchor *a, const lodestone_v1_ContentAnchor *m)
{
	memset(a, 0, sizeof(*a));
	copy_str(a->id, sizeof(a->id), m->id);
	put_vec(a->position, &m->pose.position);
	a->orientation[0] = m->pose.orientation.w;
	a->orientation[1] = m->pose.orientation.x;
	a->orientation[2] = m->pose.orientation.y;
	a->orientation[3] = m->pose.orientation.z;
	a->payload_len = m->payload.size;
	memcpy(a->payload, m->payload.bytes, m->payload.size);
	copy_str(a->owner, sizeof(a->owner), m->owner);
	a->version = m->version;
	a->deleted = m->deleted;
	a->updated_us = m->updated_us;
}

static void stats_from(struct lsc_link_stats *s, const lodestone_v1_LinkStats *m)
{
	s->frames_ok = m->frames_ok;
	s->frames_bad_crc = m->frames_bad_crc;
	s->frames_oversize = m->frames_oversize;
	s->frames_version = m->frames_version;
	s->frames_malformed = m->frames_malformed;
	s->bytes_skipped = m->bytes_skipped;
	s->messages_duplicate = m->messages_duplicate;
	s->messages_out_of_order = m->messages_out_of_order;
	s->messages_dropped_queue = m->messages_dropped_queue;
	s->messages_dropped_rate = m->messages_dropped_rate;
	s->messages_lost = m->messages_lost;
	s->frames_truncated = m->frames_truncated;
	s->messages_unsupported = m->messages_unsupported;
}

/* Sequence rules of PROTOCOL.md: 1 = deliver, 0 = drop (counted). */
static int accept_seq(lsc_client *c, uint32_t s, pb_size_t body)
{
	if (s == 0) {
		if (body == lodestone_v1_Envelope_error_tag ||
		    body == lodestone_v1_Envelope_hello_tag) {
			return 1;
		}
		c->stats.messages_unsupported++;
		return 0;
	}
	if (s > c->last_seq) {
		uint32_t gap = s - c->last_seq;

		c->stats.messages_lost += gap - 1;
		c->seen = gap >= 64 ? 1 : ((c->seen << gap) | 1);
		c->last_seq = s;
		return 1;
	}
	uint32_t back = c->last_seq - s;

	if (back < 64 && ((c->seen >> back) & 1u)) {
		c->stats.messages_duplicate++;
	} else {
		c->stats.messages_out_of_order++;
	}
	return 0;
}

static void on_envelope(lsc_client *c, const ls_envelope *e)
{
	struct lsc_event *ev;

	if (e->which_body == lodestone_v1_Envelope_welcome_tag) {
		copy_str(c->session_id, sizeof(c->session_id), e->body.welcome.session_id);
		c->map_version = e->body.welcome.map_version;
		return;
	}
	if (e->which_body != lodestone_v1_Envelope_pose_tag &&
	    e->which_body != lodestone_v1_Envelope_content_tag &&
	    e->which_body != lodestone_v1_Envelope_error_tag &&
	    e->which_body != lodestone_v1_Envelope_stats_tag) {
		c->stats.messages_unsupported++;
		return;
	}
	ev = &c->events[(c->ev_head + c->ev_len) % EVENTS_CAP];
	c->ev_len++;
	memset(ev, 0, sizeof(*ev));
	ev->seq = e->seq;
	switch (e->which_body) {
	case lodestone_v1_Envelope_pose_tag: {
		const lodestone_v1_PoseEstimate *p = &e->body.pose;

		ev->type = LSC_EVENT_POSE;
		ev->u.pose.time_us = p->time_us;
		put_vec(ev->u.pose.position, &p->position);
		ev->u.pose.theta = p->theta;
		put_vec(ev->u.pose.translation, &p->translation);
		ev->u.pose.sigma_xy = p->sigma_xy;
		ev->u.pose.sigma_z = p->sigma_z;
		ev->u.pose.sigma_theta = p->sigma_theta;
		ev->u.pose.status = (int)p->status;
		ev->u.pose.scale = p->scale;
		ev->u.pose.range_seq = p->range_seq;
		ev->u.pose.input_seq = p->input_seq;
		break;
	}
	case lodestone_v1_Envelope_content_tag:
		ev->type = LSC_EVENT_CONTENT;
		anchor_from(&ev->u.anchor, &e->body.content);
		break;
	case lodestone_v1_Envelope_error_tag:
		ev->type = LSC_EVENT_ERROR;
		ev->u.error.code = (int)e->body.error.code;
		copy_str(ev->u.error.text, sizeof(ev->u.error.text), e->body.error.text);
		ev->u.error.ref_seq = e->body.error.ref_seq;
		break;
	default:
		ev->type = LSC_EVENT_STATS;
		stats_from(&ev->u.stats, &e->body.stats);
		break;
	}
}

static void feed(lsc_client *c, const uint8_t *p, size_t n)
{
	for (;;) {
		size_t used = 0;
		struct ls_frame f;
		int ev = ls_frame_decoder_feed(&c->dec, p, n, &used, &f);

		p += used;
		n -= used;
		if (ev == LS_FRAME_NEED_MORE) {
			break;
		}
		if (ev != LS_FRAME_OK) {
			continue;
		}
		if (ls_msg_decode(f.payload, f.len, &c->env) != 0) {
			c->stats.frames_malformed++;
			continue;
		}
		if (accept_seq(c, c->env.seq, c->env.which_body)) {
			on_envelope(c, &c->env);
		}
	}
}

static ssize_t raw_read(lsc_client *c, uint8_t *p, size_t n)
{
	if (c->ssl) {
		int r = SSL_read(c->ssl, p, n > INT32_MAX ? INT32_MAX : (int)n);

		if (r > 0) {
			return r;
		}
		switch (SSL_get_error(c->ssl, r)) {
		case SSL_ERROR_WANT_READ:
			return -EAGAIN;
		case SSL_ERROR_WANT_WRITE:
			c->tls_want_write = 1;
			return -EAGAIN;
		case SSL_ERROR_ZERO_RETURN:
			return 0;
		default:
			ERR_clear_error();
			return 0;
		}
	}
	ssize_t r = recv(c->fd, p, n, 0);

	return r < 0 ? -errno : r;
}

int lsc_read(lsc_client *c)
{
	uint8_t buf[16384];

	/* leave room for the events one read can produce (frames of at least 12 bytes) */
	while (!c->closed && c->ev_len + sizeof(buf) / LS_FRAME_OVERHEAD <= EVENTS_CAP) {
		ssize_t r = raw_read(c, buf, sizeof(buf));

		if (r == -EINTR) {
			continue;
		}
		if (r == -EAGAIN || r == -EWOULDBLOCK) {
			break;
		}
		if (r <= 0) {
			c->closed = 1;
			break;
		}
		feed(c, buf, (size_t)r);
		if (!c->ssl && (size_t)r < sizeof(buf)) {
			break;
		}
	}
	{
		const struct ls_frame_stats *d = &c->dec.stats;

		c->stats.frames_ok = d->frames_ok;
		c->stats.frames_bad_crc = d->bad_header + d->bad_payload;
		c->stats.frames_oversize = d->oversize;
		c->stats.frames_version = d->bad_version;
		c->stats.bytes_skipped = d->bytes_skipped;
		c->stats.frames_truncated = d->truncated;
	}
	if (c->closed && c->ev_len == 0) {
		return -EPIPE;
	}
	return (int)c->ev_len;
}

int lsc_next_event(lsc_client *c, struct lsc_event *ev)
{
	if (c->ev_len == 0) {
		return 0;
	}
	*ev = c->events[c->ev_head];
	c->ev_head = (c->ev_head + 1) % EVENTS_CAP;
	c->ev_len--;
	return 1;
}

int lsc_wait(lsc_client *c, int timeout_ms)
{
	struct pollfd p = {c->fd, POLLIN, 0};

	if (c->ev_len > 0) {
		timeout_ms = 0;
	}
	if (lsc_want_write(c)) {
		p.events |= POLLOUT;
	}
	if (poll(&p, 1, timeout_ms) < 0 && errno != EINTR) {
		return -errno;
	}
	if (lsc_want_write(c)) {
		int rc = lsc_flush(c);

		if (rc < 0 && c->ev_len == 0) {
			return rc;
		}
	}
	return lsc_read(c);
}

void lsc_get_link_stats(const lsc_client *c, struct lsc_link_stats *s)
{
	*s = c->stats;
}

/* ---- sending ------------------------------------------------------------------------------- */

int lsc_send_vio(lsc_client *c, const struct lsc_vio *v, uint32_t *seq)
{
	ls_envelope *e = &c->env;

	memset(e, 0, sizeof(*e));
	e->which_body = lodestone_v1_Envelope_vio_tag;
	e->body.vio.time_us = v->time_us;
	e->body.vio.has_position = true;
	e->body.vio.position.x = v->position[0];
	e->body.vio.position.y = v->position[1];
	e->body.vio.position.z = v->position[2];
	e->body.vio.has_orientation = true;
	e->body.vio.orientation.w = v->orientation[0];
	e->body.vio.orientation.x = v->orientation[1];
	e->body.vio.orientation.y = v->orientation[2];
	e->body.vio.orientation.z = v->orientation[3];
	e->body.vio.tracking = v->tracking == 2 ? lodestone_v1_TrackingState_TRACKING_NORMAL
			       : v->tracking == 1
				       ? lodestone_v1_TrackingState_TRACKING_LIMITED
				       : lodestone_v1_TrackingState_TRACKING_NOT_AVAILABLE;
	return queue_env(c, e, seq);
}

int lsc_send_mag(lsc_client *c, const struct lsc_mag *m, uint32_t *seq)
{
	return lsc_send_mag_biased(c, m, NULL, seq);
}

int lsc_send_mag_biased(lsc_client *c, const struct lsc_mag *m, const float platform_bias_ut[3],
			uint32_t *seq)
{
	ls_envelope *e = &c->env;

	memset(e, 0, sizeof(*e));
	if (platform_bias_ut) {
		e->body.mag.has_platform_bias_ut = true;
		e->body.mag.platform_bias_ut.x = platform_bias_ut[0];
		e->body.mag.platform_bias_ut.y = platform_bias_ut[1];
		e->body.mag.platform_bias_ut.z = platform_bias_ut[2];
	}
	e->which_body = lodestone_v1_Envelope_mag_tag;
	e->body.mag.time_us = m->time_us;
	e->body.mag.has_field_ut = true;
	e->body.mag.field_ut.x = m->field_ut[0];
	e->body.mag.field_ut.y = m->field_ut[1];
	e->body.mag.field_ut.z = m->field_ut[2];
	e->body.mag.calibrated = m->calibrated != 0;
	e->body.mag.accuracy = m->calibrated ? lodestone_v1_MagAccuracy_MAG_ACCURACY_HIGH
					     : lodestone_v1_MagAccuracy_MAG_ACCURACY_UNRELIABLE;
	return queue_env(c, e, seq);
}

int lsc_send_range(lsc_client *c, const struct lsc_range *r, uint32_t *seq)
{
	ls_envelope *e = &c->env;

	memset(e, 0, sizeof(*e));
	e->which_body = lodestone_v1_Envelope_range_tag;
	e->body.range.tag_id = r->tag_id;
	e->body.range.beacon_id = r->beacon_id;
	e->body.range.seq = r->seq;
	e->body.range.range_mm = r->range_mm;
	e->body.range.tag_time_us = r->tag_time_us;
	e->body.range.has_quality = true;
	e->body.range.quality.nlos = r->nlos;
	return queue_env(c, e, seq);
}

int lsc_send_anchor(lsc_client *c, const struct lsc_anchor *a, uint32_t *seq)
{
	ls_envelope *e = &c->env;
	lodestone_v1_ContentAnchor *m = &e->body.content;

	if (a->payload_len > sizeof(m->payload.bytes)) {
		return -EMSGSIZE;
	}
	memset(e, 0, sizeof(*e));
	e->which_body = lodestone_v1_Envelope_content_tag;
	copy_str(m->id, sizeof(m->id), a->id);
	m->has_pose = true;
	m->pose.has_position = true;
	m->pose.position.x = a->position[0];
	m->pose.position.y = a->position[1];
	m->pose.position.z = a->position[2];
	m->pose.has_orientation = true;
	m->pose.orientation.w = a->orientation[0];
	m->pose.orientation.x = a->orientation[1];
	m->pose.orientation.y = a->orientation[2];
	m->pose.orientation.z = a->orientation[3];
	m->payload.size = (pb_size_t)a->payload_len;
	memcpy(m->payload.bytes, a->payload, a->payload_len);
	m->version = a->version;
	m->deleted = a->deleted != 0;
	return queue_env(c, e, seq);
}

int lsc_request_stats(lsc_client *c, uint32_t *seq)
{
	ls_envelope *e = &c->env;

	memset(e, 0, sizeof(*e));
	e->which_body = lodestone_v1_Envelope_stats_tag;
	return queue_env(c, e, seq);
}

int lsc_send_raw(lsc_client *c, const uint8_t *bytes, size_t len)
{
	return queue_bytes(c, bytes, len);
}

/* ---- connection ---------------------------------------------------------------------------- */

static int wait_fd(int fd, short events, int64_t deadline)
{
	for (;;) {
		int64_t left = deadline - now_ms();
		struct pollfd p = {fd, events, 0};
		int rc;

		if (left <= 0) {
			return -ETIMEDOUT;
		}
		rc = poll(&p, 1, (int)left);
		if (rc > 0) {
			return 0;
		}
		if (rc < 0 && errno != EINTR) {
			return -errno;
		}
	}
}

static int open_socket(const struct lsc_options *o, int64_t deadline, char *err, size_t errlen)
{
	struct addrinfo hints, *res = NULL, *a;
	int rc, last = -ECONNREFUSED;

	memset(&hints, 0, sizeof(hints));
	hints.ai_family = AF_UNSPEC;
	hints.ai_socktype = SOCK_STREAM;
	rc = getaddrinfo(o->host, o->port, &hints, &res);
	if (rc != 0) {
		set_err(err, errlen, "cannot resolve: %s", gai_strerror(rc));
		return -EHOSTUNREACH;
	}
	for (a = res; a; a = a->ai_next) {
		int fd = socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC,
				a->ai_protocol);
		int one = 1, soerr = 0;
		socklen_t sl = sizeof(soerr);

		if (fd < 0) {
			last = -errno;
			continue;
		}
		setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
		if (connect(fd, a->ai_addr, a->ai_addrlen) < 0 && errno != EINPROGRESS) {
			last = -errno;
			close(fd);
			continue;
		}
		rc = wait_fd(fd, POLLOUT, deadline);
		if (rc == 0 && getsockopt(fd, SOL_SOCKET, SO_ERROR, &soerr, &sl) == 0 &&
		    soerr == 0) {
			freeaddrinfo(res);
			return fd;
		}
		last = rc < 0 ? rc : -soerr;
		close(fd);
	}
	freeaddrinfo(res);
	set_err(err, errlen, "cannot connect: %s", strerror(-last));
	return last;
}

static int tls_handshake(lsc_client *c, const struct lsc_options *o, int64_t deadline, char *err,
			 size_t errlen)
{
	c->ctx = SSL_CTX_new(TLS_client_method());
	if (!c->ctx) {
		set_err(err, errlen, "TLS: %s", "cannot create a context");
		return -ENOMEM;
	}
	SSL_CTX_set_min_proto_version(c->ctx, TLS1_2_VERSION);
	SSL_CTX_set_mode(c->ctx,
			 SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
	SSL_CTX_set_verify(c->ctx, SSL_VERIFY_PEER, NULL);
	if (o->tls_ca_file ? SSL_CTX_load_verify_locations(c->ctx, o->tls_ca_file, NULL) != 1
			   : SSL_CTX_set_default_verify_paths(c->ctx) != 1) {
		set_err(err, errlen, "TLS: cannot load the CA file %s", o->tls_ca_file);
		return -EPROTO;
	}
	c->ssl = SSL_new(c->ctx);
	if (!c->ssl) {
		return -ENOMEM;
	}
	{
		const char *name = o->tls_server_name ? o->tls_server_name : o->host;
		unsigned char ip[16];

		if (inet_pton(AF_INET, name, ip) == 1 || inet_pton(AF_INET6, name, ip) == 1) {
			/* an address: match the certificate's IP SANs, and send no SNI */
			X509_VERIFY_PARAM_set1_ip_asc(SSL_get0_param(c->ssl), name);
		} else {
			SSL_set_tlsext_host_name(c->ssl, name);
			SSL_set1_host(c->ssl, name);
		}
	}
	SSL_set_fd(c->ssl, c->fd);
	for (;;) {
		int rc = SSL_connect(c->ssl), w;

		if (rc == 1) {
			return 0;
		}
		switch (SSL_get_error(c->ssl, rc)) {
		case SSL_ERROR_WANT_READ:
			w = wait_fd(c->fd, POLLIN, deadline);
			break;
		case SSL_ERROR_WANT_WRITE:
			w = wait_fd(c->fd, POLLOUT, deadline);
			break;
		default: {
			char b[256];

			ERR_error_string_n(ERR_get_error(), b, sizeof(b));
			set_err(err, errlen, "TLS handshake failed: %s", b);
			return -EPROTO;
		}
		}
		if (w < 0) {
			set_err(err, errlen, "TLS handshake: %s", strerror(-w));
			return w;
		}
	}
}

int lsc_connect(const struct lsc_options *o, lsc_client **out, char *err, size_t errlen)
{
	lsc_client *c;
	int64_t deadline;
	ls_envelope *e;
	int rc;

	*out = NULL;
	if (!o || !o->host || !o->port || !o->token || strlen(o->token) > 64) {
		set_err(err, errlen, "%s", "host, port and a token (at most 64 characters) needed");
		return -EINVAL;
	}
	c = calloc(1, sizeof(*c));
	if (!c) {
		return -ENOMEM;
	}
	c->events = calloc(EVENTS_CAP, sizeof(*c->events));
	if (!c->events) {
		free(c);
		return -ENOMEM;
	}
	c->max_pending = o->max_pending ? o->max_pending : (1u << 20);
	ls_frame_decoder_init(&c->dec);
	deadline = now_ms() + (o->timeout_ms > 0 ? o->timeout_ms : 5000);
	c->fd = open_socket(o, deadline, err, errlen);
	if (c->fd < 0) {
		rc = c->fd;
		c->fd = -1;
		lsc_close(c);
		return rc;
	}
	if (o->tls) {
		rc = tls_handshake(c, o, deadline, err, errlen);
		if (rc < 0) {
			lsc_close(c);
			return rc;
		}
	}
	e = &c->env;
	memset(e, 0, sizeof(*e));
	e->which_body = lodestone_v1_Envelope_hello_tag;
	e->body.hello.protocol_version = 1;
	copy_str(e->body.hello.device_id, sizeof(e->body.hello.device_id), o->device_id);
	copy_str(e->body.hello.token, sizeof(e->body.hello.token), o->token);
	e->body.hello.capabilities = o->capabilities ? o->capabilities
						     : (LSC_CAP_VIO | LSC_CAP_MAG | LSC_CAP_RANGES |
							LSC_CAP_CONTENT | LSC_CAP_POSE);
	copy_str(e->body.hello.software, sizeof(e->body.hello.software),
		 o->software ? o->software : "liblodestone-client/" LSC_VERSION);
	rc = queue_env(c, e, NULL);
	while (rc == 0 && c->session_id[0] == '\0') {
		struct lsc_event ev;

		if (now_ms() >= deadline) {
			rc = -ETIMEDOUT;
			set_err(err, errlen, "%s", "no Welcome in time");
			break;
		}
		rc = lsc_wait(c, (int)(deadline - now_ms()));
		if (rc < 0) {
			set_err(err, errlen, "%s", "the server closed the connection");
			rc = -EPROTO;
			break;
		}
		rc = 0;
		/* an Error before Welcome is a refusal */
		while (c->session_id[0] == '\0' && lsc_next_event(c, &ev)) {
			if (ev.type == LSC_EVENT_ERROR) {
				set_err(err, errlen, "refused: %s", ev.u.error.text);
				rc = ev.u.error.code == 2 ? -EACCES : -EPROTO;
				break;
			}
		}
	}
	if (rc < 0) {
		lsc_close(c);
		return rc;
	}
	*out = c;
	return 0;
}

void lsc_close(lsc_client *c)
{
	if (!c) {
		return;
	}
	if (c->ssl) {
		SSL_shutdown(c->ssl);
		SSL_free(c->ssl);
	}
	if (c->ctx) {
		SSL_CTX_free(c->ctx);
	}
	if (c->fd >= 0) {
		close(c->fd);
	}
	free(c->out);
	free(c->events);
	free(c);
}

int lsc_fd(const lsc_client *c)
{
	return c->fd;
}

const char *lsc_session_id(const lsc_client *c)
{
	return c->session_id;
}

uint32_t lsc_map_version(const lsc_client *c)
{
	return c->map_version;
}

void lsc_beac_to_ar(const struct lsc_pose *p, const float beac[3], float ar[3])
{
	const double s = sin((double)p->theta), co = cos((double)p->theta);
	const double dx = (double)beac[0] - p->translation[0];
	const double dy = (double)beac[1] - p->translation[1];

	/* X_AR = R(−θ)(X_BEAC − T) */
	ar[0] = (float)(co * dx + s * dy);
	ar[1] = (float)(-s * dx + co * dy);
	ar[2] = (float)((double)beac[2] - p->translation[2]);
}
