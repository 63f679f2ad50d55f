/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The smallest app on liblodestone-client: connect with a token, stream a phone standing still
 * (VIO at 60 Hz, no ranges: the daemon answers once it has ranges), print what comes back.
 *
 *   cc example.c $(pkg-config --cflags --libs lodestone-client) -o example
 *   ./example HOST PORT TOKEN [SECONDS]
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "lodestone_client.h"

static uint64_t now_us(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

int main(int argc, char **argv)
{
	struct lsc_options o = {0};
	lsc_client *c = NULL;
	char err[256] = "";
	int rc;

	if (argc < 4) {
		fprintf(stderr, "usage: %s HOST PORT TOKEN [SECONDS]\n", argv[0]);
		return 2;
	}
	o.host = argv[1];
	o.port = argv[2];
	o.token = argv[3];
	rc = lsc_connect(&o, &c, err, sizeof(err));
	if (rc < 0) {
		fprintf(stderr, "connect: %s (%d)\n", err, rc);
		return 1;
	}
	printf("session %s, map version %u\n", lsc_session_id(c), lsc_map_version(c));
	const uint64_t start = now_us();
	const uint64_t seconds = argc > 4 ? (uint64_t)atoi(argv[4]) : 1u;
	uint64_t next = start;
	while (now_us() - start < seconds * 1000000u) {
		struct lsc_event ev;

		if (now_us() >= next) {
			struct lsc_vio v = {
				.time_us = next, .orientation = {1, 0, 0, 0}, .tracking = 2};

			(void)lsc_send_vio(c, &v, NULL);
			next += 16667;
		}
		if (lsc_wait(c, 5) < 0) {
			fprintf(stderr, "the server closed the connection\n");
			break;
		}
		while (lsc_next_event(c, &ev)) {
			if (ev.type == LSC_EVENT_POSE) {
				printf("pose status %d at (%.2f, %.2f)\n", ev.u.pose.status,
				       (double)ev.u.pose.position[0],
				       (double)ev.u.pose.position[1]);
			} else if (ev.type == LSC_EVENT_CONTENT) {
				printf("anchor %s v%u\n", ev.u.anchor.id, ev.u.anchor.version);
			} else if (ev.type == LSC_EVENT_ERROR) {
				printf("error %d: %s\n", ev.u.error.code, ev.u.error.text);
			}
		}
	}
	lsc_close(c);
	return 0;
}
