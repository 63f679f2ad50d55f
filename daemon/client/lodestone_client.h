/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file lodestone_client.h
 * @brief liblodestone-client: what a phone app links to talk to lodestoned.
 *
 * Connect with a device token, stream VIO poses, magnetometer samples and the ranges the tag
 * relays, and receive the daemon's pose estimates and the shared AR content. The wire format
 * (framing, the Envelope schema) is proto/PROTOCOL.md; this library hides it behind plain
 * structs. The library is single-threaded and non-blocking after lsc_connect(): the app polls
 * lsc_fd() in its own run loop (POLLIN always, POLLOUT while lsc_want_write()), then calls
 * lsc_read() / lsc_flush() and takes events with lsc_next_event(). Or it calls lsc_wait().
 *
 * Ownership: lsc_connect() allocates the client; lsc_close() frees it and closes the socket.
 * No call keeps a pointer to the caller's structs. Errors are negative errno values.
 *
 * Frames: positions and anchors are in F_BEAC (the building) unless named _ar; a pose carries
 * θ and T with X_BEAC = R(θ) X_AR + T (paper Eq. 1); lsc_beac_to_ar() inverts it.
 */
#ifndef LODESTONE_CLIENT_H
#define LODESTONE_CLIENT_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define LSC_VERSION "0.1.0"

typedef struct lsc_client lsc_client;

/** Capability bits of Hello (proto Capability). */
enum {
	LSC_CAP_VIO = 1,
	LSC_CAP_MAG = 2,
	LSC_CAP_RANGES = 4,
	LSC_CAP_CONTENT = 8,
	LSC_CAP_POSE = 16,
	LSC_CAP_BEACON = 32,
};

struct lsc_options {
	const char *host;            /**< required */
	const char *port;            /**< required, e.g. "7700" */
	const char *token;           /**< required: from `lodestone device add` */
	const char *device_id;       /**< NULL or "": the token's device; ":N": sub-device N */
	uint32_t capabilities;       /**< 0: VIO | MAG | RANGES | CONTENT | POSE */
	const char *software;        /**< NULL: "liblodestone-client/0.1.0" */
	int tls;                     /**< non-zero: TLS */
	const char *tls_ca_file;     /**< CA file to verify the server with (NULL: system CAs) */
	const char *tls_server_name; /**< name to verify (NULL: host) */
	int timeout_ms;              /**< connect, handshake and Welcome; 0: 5000 */
	size_t max_pending;          /**< bytes buffered for sending; 0: 1 MiB */
};

struct lsc_vio {
	uint64_t time_us;     /**< phone clock */
	float position[3];    /**< [m] F_AR, z up */
	float orientation[4]; /**< w, x, y, z: rotation F_DEV -> F_AR */
	int tracking;         /**< 0 not available, 1 limited, 2 normal */
};

struct lsc_mag {
	uint64_t time_us;  /**< phone clock */
	float field_ut[3]; /**< [µT] F_DEV */
	int calibrated;
};

struct lsc_range {
	uint32_t tag_id, beacon_id;
	uint32_t seq; /**< the tag's exchange counter */
	int32_t range_mm;
	uint64_t tag_time_us; /**< the tag's clock */
	float nlos;           /**< 0..1, < 0 unknown */
};

struct lsc_pose {
	uint64_t time_us;     /**< phone clock of the newest input it reflects */
	float position[3];    /**< device in F_BEAC [m] */
	float theta;          /**< θ_AR->BEAC [rad] */
	float translation[3]; /**< T_AR->BEAC [m] */
	float sigma_xy, sigma_z, sigma_theta;
	int status; /**< 0 initializing, 1 converging, 2 tracking, 3 lost */
	float scale;
	uint32_t range_seq; /**< newest RangeReport.seq folded in */
	uint32_t input_seq; /**< seq returned by the lsc_send_* call this pose answers (0: none) */
};

struct lsc_anchor {
	char id[37];          /**< "" when creating: the server names it */
	float position[3];    /**< F_BEAC [m] */
	float orientation[4]; /**< w, x, y, z: object -> F_BEAC */
	uint8_t payload[256];
	size_t payload_len;
	char owner[33];      /**< set by the server */
	uint32_t version;    /**< when editing: the version edited from (0: create) */
	int deleted;         /**< set to delete */
	uint64_t updated_us; /**< server time of the last change */
};

struct lsc_link_stats {
	uint64_t frames_ok, frames_bad_crc, frames_oversize, frames_version, frames_malformed;
	uint64_t bytes_skipped, messages_duplicate, messages_out_of_order;
	uint64_t messages_dropped_queue, messages_dropped_rate, messages_lost;
	uint64_t frames_truncated, messages_unsupported;
};

enum lsc_event_type {
	LSC_EVENT_POSE = 1,
	LSC_EVENT_CONTENT =
		2,           /**< an anchor was created, changed or deleted (or sent at connect) */
	LSC_EVENT_ERROR = 3, /**< the server reports a problem (ERROR_CONFLICT, ...) */
	LSC_EVENT_STATS = 4, /**< the server's counters for this connection (lsc_request_stats) */
};

struct lsc_event {
	enum lsc_event_type type;
	uint32_t seq; /**< the server's Envelope.seq */
	union {
		struct lsc_pose pose;
		struct lsc_anchor anchor;
		struct {
			int code; /**< proto ErrorCode */
			char text[129];
			uint32_t ref_seq; /**< the seq of the message that caused it */
		} error;
		struct lsc_link_stats stats;
	} u;
};

/**
 * @brief Connect, say Hello, wait for Welcome. Blocks up to timeout_ms.
 * @param err  optional buffer for a human-readable reason on failure
 * @retval 0 connected; *out owns the client
 * @retval -EINVAL bad options
 * @retval -EACCES the server refused the token (ERROR_AUTH)
 * @retval -EPROTO protocol or TLS failure
 * @retval -ETIMEDOUT no Welcome in time
 * @retval other negative errno from name resolution, socket or connect
 */
int lsc_connect(const struct lsc_options *o, lsc_client **out, char *err, size_t errlen);

/** @brief Close the connection and free the client (NULL is ignored). */
void lsc_close(lsc_client *c);

/** @brief The socket, for the app's poll loop. */
int lsc_fd(const lsc_client *c);
/** @brief Welcome.session_id: the same again when the device reconnects within the linger. */
const char *lsc_session_id(const lsc_client *c);
/** @brief Welcome.map_version. */
uint32_t lsc_map_version(const lsc_client *c);

/**
 * @brief Queue a message (sent by lsc_flush() or lsc_wait()).
 * @param seq optional: its Envelope.seq (poses answering it carry it as input_seq)
 * @retval 0 queued
 * @retval -ENOBUFS more than max_pending bytes are waiting: flush first
 * @retval -EPIPE the connection is closed
 */
int lsc_send_vio(lsc_client *c, const struct lsc_vio *v, uint32_t *seq);
int lsc_send_mag(lsc_client *c, const struct lsc_mag *m, uint32_t *seq);
int lsc_send_range(lsc_client *c, const struct lsc_range *r, uint32_t *seq);
/**
 * @brief lsc_send_mag() with the platform's own calibration offset: @p platform_bias_ut is the
 * uncalibrated minus the calibrated field [µT] F_DEV (iOS: CMMagnetometerData minus
 * CMCalibratedMagneticField.field). The daemon keys each phone's residual hard-iron
 * calibration by it, since the platform re-estimates its offset now and then. NULL: as
 * lsc_send_mag(). Return values as lsc_send_vio().
 */
int lsc_send_mag_biased(lsc_client *c, const struct lsc_mag *m, const float platform_bias_ut[3],
			uint32_t *seq);
/** @brief Create (version 0), edit (version = the one edited from) or delete an anchor. */
int lsc_send_anchor(lsc_client *c, const struct lsc_anchor *a, uint32_t *seq);
/** @brief Ask for the server's counters of this connection (an LSC_EVENT_STATS answers). */
int lsc_request_stats(lsc_client *c, uint32_t *seq);
/** @brief Queue raw bytes as they are (tests of a server's input path). */
int lsc_send_raw(lsc_client *c, const uint8_t *bytes, size_t len);

/** @brief Bytes queued, not yet written. */
size_t lsc_pending(const lsc_client *c);
/** @brief Non-zero while bytes wait for the socket to be writable. */
int lsc_want_write(const lsc_client *c);
/**
 * @brief Write what the socket takes now. Never blocks.
 * @retval 0 everything written
 * @retval 1 some left (poll for POLLOUT)
 * @retval -EPIPE closed; other negative errno on failure
 */
int lsc_flush(lsc_client *c);
/**
 * @brief Read what arrived. Never blocks.
 * @return events now waiting (>= 0), -EPIPE once the server closed, other negative errno
 */
int lsc_read(lsc_client *c);
/** @brief Take the next event. @return 1 an event was written to *ev, 0 none waiting */
int lsc_next_event(lsc_client *c, struct lsc_event *ev);
/**
 * @brief Wait up to timeout_ms for the socket, then flush and read.
 * @return events waiting, or a negative errno as lsc_read()
 */
int lsc_wait(lsc_client *c, int timeout_ms);

/** @brief This side's receive counters (sequence gaps, damaged frames). */
void lsc_get_link_stats(const lsc_client *c, struct lsc_link_stats *s);

/** @brief F_BEAC -> F_AR with a pose: X_AR = R(−θ) (X_BEAC − T). */
void lsc_beac_to_ar(const struct lsc_pose *p, const float beac[3], float ar[3]);

#ifdef __cplusplus
}
#endif
#endif /* LODESTONE_CLIENT_H */
