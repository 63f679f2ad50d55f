/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file ls_frame.h
 * @brief Lodestone stream framing: one Envelope per frame over TCP, USB bulk, UNIX sockets.
 *
 * Frame layout (all integers little-endian; see proto/PROTOCOL.md for the rationale):
 *
 *     offset  size  field
 *     0       2     magic 0x4C 0x53 ("LS")
 *     2       1     version (LS_FRAME_VERSION)
 *     3       1     flags, reserved: senders write 0, receivers ignore
 *     4       2     payload length L, 0 .. LS_FRAME_MAX_PAYLOAD
 *     6       2     CRC-16/IBM-3740 of bytes 0..5
 *     8       L     payload: one protobuf-encoded lodestone.v1.Envelope
 *     8+L     4     CRC-32C of the payload
 *
 * Decoder invariants (tested in test/unit/proto/test_frame.c and fuzzed):
 * - it never reads or writes outside its own buffer and the caller's input;
 * - memory is fixed: one buffer of LS_FRAME_MAX_LEN bytes inside the struct, no allocation;
 * - every rejected candidate (bad header CRC, unknown version, oversize length, bad payload CRC)
 *   discards exactly one byte and the scan resumes, so a good frame that follows corrupt bytes,
 *   or hides inside a corrupt frame's claimed length, is still found;
 * - a candidate still waiting for bytes never holds back a complete good frame already
 *   buffered after it: when the input runs out, such a frame wins, and the incomplete candidate
 *   is discarded as truncated (so a frame cut short by a sender's reset does not delay the next
 *   frame until its bogus length is filled);
 * - every rejection is counted in @ref ls_frame_stats and returned as a distinct event.
 */
#ifndef LS_FRAME_H
#define LS_FRAME_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define LS_FRAME_MAGIC0      0x4Cu /* 'L' */
#define LS_FRAME_MAGIC1      0x53u /* 'S' */
#define LS_FRAME_VERSION     1u
#define LS_FRAME_HEADER_LEN  8u
#define LS_FRAME_TRAILER_LEN 4u
/** Largest payload protocol version 1 allows [bytes]. */
#define LS_FRAME_MAX_PAYLOAD 1024u
#define LS_FRAME_OVERHEAD    (LS_FRAME_HEADER_LEN + LS_FRAME_TRAILER_LEN)
#define LS_FRAME_MAX_LEN     (LS_FRAME_MAX_PAYLOAD + LS_FRAME_OVERHEAD)

/** Events returned by ls_frame_decoder_feed(). Negative values are rejections. */
enum ls_frame_event {
	LS_FRAME_NEED_MORE = 0,    /**< all input taken, no complete frame buffered */
	LS_FRAME_OK = 1,           /**< a frame was decoded */
	LS_FRAME_BAD_HEADER = -1,  /**< magic found, header CRC wrong */
	LS_FRAME_BAD_VERSION = -2, /**< good header, version not LS_FRAME_VERSION */
	LS_FRAME_OVERSIZE = -3,    /**< good header, length > LS_FRAME_MAX_PAYLOAD */
	LS_FRAME_BAD_PAYLOAD = -4, /**< good header, payload CRC wrong */
	LS_FRAME_TRUNCATED = -5,   /**< incomplete candidate overtaken by a complete frame */
};

/** Counters of everything the decoder saw; never reset by the decoder. */
struct ls_frame_stats {
	uint64_t frames_ok;
	uint64_t bad_header;
	uint64_t bad_version;
	uint64_t oversize;
	uint64_t bad_payload;
	uint64_t truncated;
	uint64_t bytes_skipped; /**< bytes discarded while looking for a frame */
};

/** A decoded frame. @c payload points into the decoder; valid until the next feed call. */
struct ls_frame {
	const uint8_t *payload;
	size_t len;
	uint8_t version;
	uint8_t flags;
};

/** Streaming decoder. Plain struct: embed it, zero it with ls_frame_decoder_init(). */
struct ls_frame_decoder {
	/** Holds at most LS_FRAME_MAX_LEN bytes from @c start; twice that so compaction (a
	 *  memmove) happens once per LS_FRAME_MAX_LEN bytes consumed, not once per frame. */
	uint8_t buf[2 * LS_FRAME_MAX_LEN];
	size_t start;         /**< offset of the oldest held byte */
	size_t len;           /**< bytes held from @c start */
	size_t drop;          /**< bytes of the frame delivered last call, dropped on the next */
	uint8_t last_version; /**< version byte of the last LS_FRAME_BAD_VERSION candidate */
	struct ls_frame_stats stats;
};

/** @brief Reset @p d to empty with zeroed statistics. */
void ls_frame_decoder_init(struct ls_frame_decoder *d);

/**
 * @brief Feed bytes to the decoder and take out at most one event.
 *
 * Call in a loop: advance the input by *@p consumed each time, and keep calling (also with
 * @p in_len == 0) until it returns LS_FRAME_NEED_MORE; only then is all input taken and every
 * complete frame delivered.
 *
 * @param d        decoder
 * @param in       new bytes (may be NULL when @p in_len is 0)
 * @param in_len   number of new bytes
 * @param consumed out: how many of @p in were taken (always set)
 * @param out      out: the frame, when LS_FRAME_OK is returned
 * @return an @ref ls_frame_event
 */
int ls_frame_decoder_feed(struct ls_frame_decoder *d, const uint8_t *in, size_t in_len,
			  size_t *consumed, struct ls_frame *out);

/**
 * @brief Write one frame around @p payload.
 * @param payload  payload bytes (may be NULL when @p len is 0)
 * @param len      payload length, at most LS_FRAME_MAX_PAYLOAD
 * @param out      destination, @p cap bytes
 * @return frame length (len + LS_FRAME_OVERHEAD) on success
 * @retval -EMSGSIZE @p len exceeds LS_FRAME_MAX_PAYLOAD
 * @retval -ENOSPC @p cap is too small
 */
int ls_frame_encode(const uint8_t *payload, size_t len, uint8_t *out, size_t cap);

/**
 * @brief Write a frame header with an explicit version (tests, version negotiation).
 * @return LS_FRAME_HEADER_LEN, or -EMSGSIZE / -ENOSPC as ls_frame_encode()
 */
int ls_frame_write_header(uint8_t version, size_t len, uint8_t *out, size_t cap);

/** @brief Name of an @ref ls_frame_event, for logs. */
const char *ls_frame_event_name(int event);

#ifdef __cplusplus
}
#endif
#endif /* LS_FRAME_H */
