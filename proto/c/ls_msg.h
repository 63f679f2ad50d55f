/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file ls_msg.h
 * @brief Encode and decode lodestone.v1.Envelope (nanopb, static sizes, no allocation).
 *
 * The message structs are nanopb's, generated from proto/lodestone.proto with the sizes in
 * proto/lodestone.options. Decoding skips unknown fields (forward compatibility) and rejects
 * strings, bytes or submessages longer than their static size.
 */
#ifndef LS_MSG_H
#define LS_MSG_H

#include <stddef.h>
#include <stdint.h>

#include "lodestone.pb.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef lodestone_v1_Envelope ls_envelope;

/** Which member of Envelope.body is set (nanopb tag numbers, 0 when none). */
#define LS_BODY(env) ((env)->which_body)

/**
 * @brief Encode @p env as protobuf (no frame).
 * @param[out] len bytes written
 * @retval 0 success
 * @retval -ENOSPC @p cap too small
 * @retval -EINVAL @p env cannot be encoded (e.g. a string not terminated within its size)
 */
int ls_msg_encode(const ls_envelope *env, uint8_t *out, size_t cap, size_t *len);

/**
 * @brief Decode protobuf bytes into @p env (zeroed first).
 * @retval 0 success
 * @retval -EBADMSG not a valid Envelope, or a field exceeds its static size
 */
int ls_msg_decode(const uint8_t *in, size_t len, ls_envelope *env);

/**
 * @brief Encode @p env and wrap it in a stream frame (ls_frame.h) in one step.
 * @param[out] len frame bytes written
 * @retval 0 success
 * @retval -ENOSPC @p cap too small (LS_FRAME_MAX_LEN always suffices)
 * @retval -EINVAL as ls_msg_encode()
 */
int ls_msg_frame(const ls_envelope *env, uint8_t *out, size_t cap, size_t *len);

/** @brief Name of the body member, e.g. "range"; "none" or "unknown". */
const char *ls_msg_body_name(pb_size_t which_body);

/**
 * @brief Render @p env as one line of proto3 JSON (proto field names; 64-bit integers as
 *        strings, enums by name, bytes base64, default values omitted), NUL-terminated.
 * @return length written (excluding NUL), or -ENOSPC when @p cap is too small
 */
int ls_msg_to_json(const ls_envelope *env, char *out, size_t cap);

#ifdef __cplusplus
}
#endif
#endif /* LS_MSG_H */
