/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * lodestone-proto: the wire protocol from a shell.
 *
 *   lodestone-proto dump [FILE]          decode a framed byte stream (default stdin) into one
 *                                        JSON line per message; rejections go to stderr, and a
 *                                        summary line of counters ends the output
 *   lodestone-proto vectors --out DIR    write the golden vectors (NAME.bin + NAME.json)
 *   lodestone-proto vectors --check DIR  compare DIR with what this build generates; exit 1
 *                                        naming every vector that differs
 */
#include <errno.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ls_frame.h"
#include "ls_msg.h"
#include "vectors.h"

#define JSON_MAX 4096

static int usage(void)
{
	fprintf(stderr, "usage: lodestone-proto dump [FILE]\n"
			"       lodestone-proto vectors (--out DIR | --check DIR)\n");
	return 2;
}

static int dump(const char *path)
{
	FILE *f = stdin;

	if (path && strcmp(path, "-") != 0) {
		f = fopen(path, "rb");
		if (!f) {
			fprintf(stderr, "lodestone-proto: %s: %s\n", path, strerror(errno));
			return 1;
		}
	}
	static struct ls_frame_decoder dec;
	static char json[JSON_MAX];
	uint8_t chunk[4096];
	uint64_t offset = 0, malformed = 0;
	size_t n;

	ls_frame_decoder_init(&dec);
	do {
		n = fread(chunk, 1, sizeof(chunk), f);
		const uint8_t *p = chunk;
		size_t left = n;

		for (;;) {
			size_t used;
			struct ls_frame fr;
			int ev = ls_frame_decoder_feed(&dec, p, left, &used, &fr);

			p += used;
			left -= used;
			offset += used;
			if (ev == LS_FRAME_NEED_MORE) {
				break;
			}
			if (ev != LS_FRAME_OK) {
				fprintf(stderr, "lodestone-proto: rejected frame candidate: %s\n",
					ls_frame_event_name(ev));
				continue;
			}
			ls_envelope env;

			if (ls_msg_decode(fr.payload, fr.len, &env) < 0) {
				malformed++;
				fprintf(stderr,
					"lodestone-proto: frame of %zu bytes is not an Envelope\n",
					fr.len);
				continue;
			}
			if (ls_msg_to_json(&env, json, sizeof(json)) < 0) {
				fprintf(stderr, "lodestone-proto: message too large to print\n");
				continue;
			}
			puts(json);
		}
	} while (n > 0);
	if (f != stdin) {
		fclose(f);
	}
	const struct ls_frame_stats *s = &dec.stats;

	printf("{\"summary\":{\"bytes\":%" PRIu64 ",\"frames_ok\":%" PRIu64
	       ",\"bad_header\":%" PRIu64 ",\"bad_version\":%" PRIu64 ",\"oversize\":%" PRIu64
	       ",\"bad_payload\":%" PRIu64 ",\"malformed\":%" PRIu64 ",\"bytes_skipped\":%" PRIu64
	       ",\"bytes_pending\":%zu}}\n",
	       offset, s->frames_ok, s->bad_header, s->bad_version, s->oversize, s->bad_payload,
	       malformed, s->bytes_skipped, dec.len - (dec.drop < dec.len ? dec.drop : dec.len));
	return 0;
}

static int write_file(const char *path, const void *data, size_t len)
{
	FILE *f = fopen(path, "wb");

	if (!f) {
		fprintf(stderr, "lodestone-proto: %s: %s\n", path, strerror(errno));
		return -1;
	}
	size_t w = fwrite(data, 1, len, f);
	int rc = fclose(f);

	if (w != len || rc != 0) {
		fprintf(stderr, "lodestone-proto: %s: write failed\n", path);
		return -1;
	}
	return 0;
}

/* Returns bytes read, or -1; reads at most cap bytes (a longer file reads as cap + 1). */
static long read_file(const char *path, uint8_t *buf, size_t cap)
{
	FILE *f = fopen(path, "rb");

	if (!f) {
		return -1;
	}
	size_t n = fread(buf, 1, cap, f);
	int extra = fgetc(f);

	fclose(f);
	return extra == EOF ? (long)n : (long)cap + 1;
}

/* The readable description of a vector: what a reader of the .bin must find in it. */
static int describe(const struct ls_vector *v, const ls_envelope *env, size_t frame_len, char *out,
		    size_t cap)
{
	static char json[JSON_MAX];
	char hex[2 * 64 + 1] = "";

	if (ls_msg_to_json(env, json, sizeof(json)) < 0) {
		return -ENOSPC;
	}
	for (size_t i = 0; i < v->unknown_len && i < 64; i++) {
		snprintf(hex + 2 * i, 3, "%02x", v->unknown[i]);
	}
	unsigned version = v->frame_version ? v->frame_version : LS_FRAME_VERSION;
	int n = snprintf(out, cap,
			 "{\n"
			 "  \"name\": \"%s\",\n"
			 "  \"description\": \"%s\",\n"
			 "  \"frame_version\": %u,\n"
			 "  \"frame_len\": %zu,\n"
			 "  \"payload_len\": %zu,\n"
			 "  \"expect\": \"%s\",\n"
			 "  \"unknown_fields_hex\": \"%s\",\n"
			 "  \"envelope\": %s\n"
			 "}\n",
			 v->name, v->description, version, frame_len, frame_len - LS_FRAME_OVERHEAD,
			 version == LS_FRAME_VERSION ? "ok" : "bad-version", hex, json);
	return n < 0 || (size_t)n >= cap ? -ENOSPC : n;
}

static int vectors(const char *mode, const char *dir)
{
	static uint8_t frame[LS_FRAME_MAX_LEN], disk[LS_FRAME_MAX_LEN + 1];
	static char desc[JSON_MAX + 1024], disk_desc[JSON_MAX + 1024 + 1];
	char path[4096];
	int bad = 0;
	int check = strcmp(mode, "--check") == 0;

	for (size_t i = 0; i < ls_vectors_count; i++) {
		const struct ls_vector *v = &ls_vectors[i];
		ls_envelope env;
		size_t len;

		if (ls_vector_frame(v, &env, frame, sizeof(frame), &len) < 0) {
			fprintf(stderr, "lodestone-proto: %s: cannot encode\n", v->name);
			return 1;
		}
		int dlen = describe(v, &env, len, desc, sizeof(desc));

		if (dlen < 0) {
			fprintf(stderr, "lodestone-proto: %s: description too long\n", v->name);
			return 1;
		}
		snprintf(path, sizeof(path), "%s/%s.bin", dir, v->name);
		if (check) {
			long n = read_file(path, disk, sizeof(disk));

			if (n != (long)len || memcmp(disk, frame, len) != 0) {
				fprintf(stderr,
					"vector %s: %s differs from this build's encoding\n",
					v->name, path);
				bad = 1;
			}
		} else if (write_file(path, frame, len) < 0) {
			return 1;
		}
		snprintf(path, sizeof(path), "%s/%s.json", dir, v->name);
		if (check) {
			long n = read_file(path, (uint8_t *)disk_desc, sizeof(disk_desc) - 1);

			if (n != dlen || memcmp(disk_desc, desc, (size_t)dlen) != 0) {
				fprintf(stderr,
					"vector %s: %s differs from this build's description\n",
					v->name, path);
				bad = 1;
			}
		} else if (write_file(path, desc, (size_t)dlen) < 0) {
			return 1;
		}
	}
	if (check) {
		printf("%zu vectors %s\n", ls_vectors_count, bad ? "DIFFER" : "match");
	} else {
		printf("wrote %zu vectors to %s\n", ls_vectors_count, dir);
	}
	return bad;
}

int main(int argc, char **argv)
{
	if (argc >= 2 && strcmp(argv[1], "dump") == 0 && argc <= 3) {
		return dump(argc == 3 ? argv[2] : NULL);
	}
	if (argc == 4 && strcmp(argv[1], "vectors") == 0 &&
	    (strcmp(argv[2], "--out") == 0 || strcmp(argv[2], "--check") == 0)) {
		return vectors(argv[2], argv[3]);
	}
	return usage();
}
