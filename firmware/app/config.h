/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file config.h
 * @brief Beacon and tag configuration files.
 *
 * Format: UTF-8 text, one "key = value" per line; "#" starts a comment; blank lines are
 * ignored; "[section]" lines prefix the keys that follow with "section." (so "[radio]" then
 * "channel = 5" is the key "radio.channel"). Every key is listed in node_config_keys() and in
 * hw/config/README.md with its unit and range; an unknown key, a repeated key, a value that
 * does not parse or is out of range, or a line that is not a key = value pair refuses the whole
 * file with file, line and key named (struct config_error). The parser is pure: it reads a
 * buffer, never the file system.
 *
 * Invariants (tested in test/unit/firmware/app/test_config.c, fuzzed by
 * test/fuzz/fuzz_config.c): it reads only text[0 .. len) (NUL bytes are an error, not an end);
 * lines longer than CONFIG_MAX_LINE are an error; on success the configuration passes
 * node_config_check(); on failure *out holds defaults, never a half-parsed file.
 */
#ifndef NODE_CONFIG_H
#define NODE_CONFIG_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "dw1000.h"
#include "lodestone.pb.h"
#include "twr.h"

#ifdef __cplusplus
extern "C" {
#endif

#define CONFIG_MAX_LINE 256
#define CONFIG_MAX_TEXT 65536

enum node_role {
	NODE_BEACON = 1,
	NODE_TAG = 2,
};

/** Everything a beacon or tag program needs, parsed once and then const. */
struct node_config {
	enum node_role role;
	uint16_t id;             /**< short address; RangeReport tag_id / beacon_id */
	char name[33];           /**< for logs; default "beacon-<id>" / "tag-<id>" */
	struct dw1000_config dw; /**< radio, PAN id, address, antenna delays, SPI clocks */
	/* board wiring */
	char spi_device[64];
	char gpio_chip[64];
	uint32_t irq_line;
	uint32_t reset_line;
	/* ranging */
	uint32_t reply_us; /**< 0 = the shortest the radio settings allow, node_reply_us() */
	uint32_t gap_us;
	bool bias_correction;
	uint16_t beacons[TWR_MAX_BEACONS];
	uint8_t n_beacons;
	uint8_t slot_index;
	uint8_t slot_count;
	uint32_t slot_us;
	uint16_t sync_beacon;
	/* operation */
	uint32_t health_ms; /**< chip health check period */
	char relay[128]; /**< "unix:/path", "tcp:host:port", "hid:/dev/hidgN", "ble:hciN", "none" */
	char can_interface[16];  /**< beacon: CAN backbone interface, "none" for none */
	uint32_t can_health_ms;  /**< beacon: health message period on the backbone */
	uint32_t config_version; /**< last configuration applied from the gateway (0: the file) */
	int log_level;           /**< enum lg_level */
};

struct config_error {
	char file[64];
	unsigned line; /**< 0: the file as a whole (e.g. a missing key) */
	char key[64];
	char msg[128];
};

/** @brief Defaults for @p role (channel 2, 64 MHz, 128 symbols, 6.8 Mb/s, 16436-tick delays). */
void node_config_default(struct node_config *c, enum node_role role);

/**
 * @brief Parse a configuration file's text.
 * @param file name used in errors
 * @retval 0 success
 * @retval -EINVAL refused; @p err says where and why
 */
__attribute__((warn_unused_result)) int node_config_parse(const char *text, size_t len,
							  const char *file, struct node_config *out,
							  struct config_error *err);

/**
 * @brief Check cross-field rules (slot index below slot count, a tag has beacons, radio valid).
 * @retval 0 / -EINVAL with @p err (line 0)
 */
__attribute__((warn_unused_result)) int node_config_check(const struct node_config *c,
							  struct config_error *err);

/**
 * @brief Apply a configuration sent by the gateway (CAN) or the phone (BLE) to @p now.
 *        proto3 zero means "keep": channel, antenna delays and slot length of 0 are kept; the
 *        slot index is taken only with a non-zero slot count. The id must be 0 or this
 *        device's (identity is the file's). The position is the gateway's business (its
 *        store) and is not used on the device. The result passes node_config_check().
 * @retval 0 @p out holds the new configuration (config_version set)
 * @retval -EINVAL refused, @p err says why; @p out untouched
 */
__attribute__((warn_unused_result)) int
node_config_apply_remote(const struct node_config *now, const lodestone_v1_BeaconConfig *in,
			 struct node_config *out, struct config_error *err);

/** @brief The configuration as the gateway and phone see it (BeaconConfig). */
void node_config_to_remote(const struct node_config *c, lodestone_v1_BeaconConfig *out);

/** @brief "file:line: key 'k': message" (or without line / key when 0 / empty). */
int config_error_format(const struct config_error *e, char *buf, size_t cap);

/**
 * @brief The TWR core's configuration: identity, TDMA, and timeouts derived from the frames'
 *        airtime at these radio settings (dw1000_frame_timing()).
 */
void node_twr_config(const struct node_config *c, struct twr_config *t);

/** @brief The reply time in use: reply_us, or when 0 one derived from the airtime. */
uint32_t node_reply_us(const struct node_config *c);

/** @brief Names of every accepted key, NULL-terminated (documentation, tests). */
const char *const *node_config_keys(void);

#ifdef __cplusplus
}
#endif
#endif /* NODE_CONFIG_H */
