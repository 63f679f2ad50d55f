/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file vectors.h
 * @brief The golden vectors of the wire protocol: each a named Envelope (or a deliberately
 *        foreign frame) whose framed bytes are committed in proto/vectors/.
 *
 * The generator (`lodestone-proto vectors --out DIR`) writes NAME.bin (one complete frame) and
 * NAME.json (a readable description with the expected decoded message). The C tests rebuild
 * every vector and compare bytes; the Python test decodes the .bin files with Google's protobuf
 * from the same .proto and compares with the .json.
 */
#ifndef LS_VECTORS_H
#define LS_VECTORS_H

#include <stddef.h>
#include <stdint.h>

#include "ls_msg.h"

struct ls_vector {
	const char *name;        /**< file stem, e.g. "03-range-typical" */
	const char *description; /**< one sentence for people */
	void (*build)(ls_envelope *env);
	/** Bytes appended after the encoded Envelope: fields a newer schema might add. */
	const uint8_t *unknown;
	size_t unknown_len;
	/** Frame header version; 0 means LS_FRAME_VERSION. */
	uint8_t frame_version;
};

extern const struct ls_vector ls_vectors[];
extern const size_t ls_vectors_count;

/**
 * @brief Build the framed bytes of vector @p v.
 * @param[out] env the Envelope the vector carries (its known fields)
 * @param[out] len frame length
 * @retval 0 success, or a negative errno from encoding
 */
int ls_vector_frame(const struct ls_vector *v, ls_envelope *env, uint8_t *out, size_t cap,
		    size_t *len);

#endif /* LS_VECTORS_H */
